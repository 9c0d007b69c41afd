"""sl3.train: Algorithm 1 of the paper, its baselines and ablations."""
