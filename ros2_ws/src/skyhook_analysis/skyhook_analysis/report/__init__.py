"""Reports of the rig: the run's configuration, predictions and report files, plots, the paper's figures."""
