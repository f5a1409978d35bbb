# A sequence file: .npz, or a folder / tracks.csv (see datasets.seqfile).
_target_: datasets.seqfile.FileDataset
path: ???
