"""flap_optimizer: NSGA-II gait search, evaluation backends and innovization analysis."""
