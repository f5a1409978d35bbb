# Advice for your own footage: which camera model to trust on a sequence without truth
# (bench.advise, docs/advice.md). COLMAP's reconstruction of the sequence is the reference
# (from the images themselves where the sequence was made from them); every method runs
# on it and is scored against it; where the sequence sits on the map (docs/map.md) gives
# the map's verdicts there. Writes advice.md, advice.csv and advice.html (reports.advice).
#   python -m bench suite=advise dataset=images dataset.path=FOLDER_OR_VIDEO
#   python -m bench suite=advise dataset=file dataset.path=tracks.npz
name: advise
advise: true
methods: [orthographic, weak, para, symmetric, affine_iterative]
trials: 1   # the advice is on one sequence, trial 0 of the dataset; kept so that a suite's
            # usual `suite.trials=N` override is accepted (it changes nothing here)
