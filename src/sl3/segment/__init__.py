"""sl3.segment: HMM initial segmentation, the alignment dynamic program (paper Algorithm 2), metrics."""
