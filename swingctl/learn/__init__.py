"""Learning beyond the train stage: training jobs, run folders, metrics, Tables I/II, reports.

Reads datasets and run folders, never a rig."""
