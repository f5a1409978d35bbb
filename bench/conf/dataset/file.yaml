# A sequence file: .npz, or a folder / tracks.csv (see datasets.seqfile).
_target_: datasets.seqfile.FileDataset
path: ???
max_bytes: ${max_file_bytes}  # below the memory-based limit (see max_file_bytes)
