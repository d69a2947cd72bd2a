"""The policy: the CVAE action-chunking Transformer with adaLN-Zero, its training, checkpoints and
published policies, and what its chunks look like teacher-forced."""
