"""sl3.train: Algorithm 1 of the paper (`sl3.train.sl3`), the baselines' training, runs and checkpoints."""
