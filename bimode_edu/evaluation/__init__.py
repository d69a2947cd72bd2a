"""The closed loop and the paper's evaluation: rollouts, TSR / MDE / slope ratio per policy, and
Table II from many."""
