"""The nightly: the regression check and its baselines, the history store, the commit that moved a cell (bisect) and its forensics."""
