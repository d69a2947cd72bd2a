"""What every figure shares: the arms' colours, a colour per directive level, display smoothing."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

LEADER, FOLLOWER, TRUTH = "tab:blue", "tab:orange", "black"
#: One colour per level 0 / 0.5 / 1 (slow..fast, weak..strong).
LEVEL_COLOURS = {0.0: "tab:green", 0.5: "tab:olive", 1.0: "tab:red"}


def level_colour(y: float) -> str:
    """The colour of directive level ``y`` (a colormap's for a level between the three)."""
    return LEVEL_COLOURS.get(round(float(y), 2), plt.cm.viridis(float(y)))


def smooth(x: np.ndarray, dt: float, window: float = 0.02) -> np.ndarray:
    """Centred moving average over ``window`` s of ``x`` (T, ...) sampled every ``dt`` s (display
    only: the RFOB's quantisation flicker)."""
    n = max(1, int(round(window / dt)))
    kernel = np.ones(n) / n
    return np.apply_along_axis(lambda v: np.convolve(v, kernel, mode="same"), 0, x)
