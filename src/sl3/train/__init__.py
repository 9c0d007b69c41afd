"""sl3.train: Algorithm 1 of the paper and the baselines' training.

- `sl3.train.sl3`: Algorithm 1, top to bottom (the HMM start, segment by Algorithm 2, label with the proposal
  model q, update pi_C, pi_E and q);
- `sl3.train.whole_demo`: the flat baselines (seq2seq, seq2seq2seq);
- `sl3.train.run`: `train` and `resume`, the entry point `sl3 train` calls;
- `sl3.train.config`: `TrainConfig`, every check of its fields, the presets and the CLI's aliases;
- `sl3.train.rundir`: the run directory (phases, checkpoints, progress records, the readers that explain damage);
- `sl3.train.fit`: one model fit to convergence (batches, precision, early stopping);
- `sl3.train.examples`: each model's training examples and objective;
- `sl3.train.lock`, `sl3.train.stop`: one writer per run directory; SIGINT / SIGTERM stop a training at a safe
  point;
- `sl3.train.setup`, `sl3.train.manifest`, `sl3.train.distributed`: a run's data and fresh models, the split,
  data parallelism under torchrun.
"""
