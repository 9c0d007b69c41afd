"""sl3.train: Algorithm 1 of the paper, its baselines and ablations."""

from sl3.train.align import load_segmenter

__all__ = ["load_segmenter"]
