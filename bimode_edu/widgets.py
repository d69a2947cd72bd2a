"""ipywidgets controls that re-run a simulation and redraw (thin callbacks; the library works)."""

from __future__ import annotations

import time

import ipywidgets as widgets
import matplotlib.pyplot as plt
from IPython.display import display

from .plots import plot_force_balance
from .teleop import TeleopRun, press


class PushExplorer(widgets.VBox):
    """A slider for the operator's push (N) on the leader; each release re-runs ``teleop.press``.

    ``last_run`` holds the latest :class:`TeleopRun`, ``runs`` counts the simulations made.
    """

    def __init__(self, push: float = 2.0, duration: float = 3.0) -> None:
        self.duration = duration
        self.slider = widgets.FloatSlider(
            value=push, min=0.0, max=6.0, step=0.5, description="push (N)",
            continuous_update=False, readout_format=".1f",
        )  # fmt: skip
        self.status = widgets.HTML()
        self.output = widgets.Output()
        self.last_run: TeleopRun | None = None
        self.runs = 0
        super().__init__([self.slider, self.status, self.output])
        self.slider.observe(self._on_change, names="value")
        self.refresh()

    def _on_change(self, change) -> None:
        self.refresh()

    def refresh(self) -> None:
        """Run the experiment at the slider's push and redraw."""
        start = time.perf_counter()
        run = press(duration=self.duration, push=float(self.slider.value))
        wall = time.perf_counter() - start
        self.last_run, self.runs = run, self.runs + 1
        j2, j3 = (run.metrics["contact_torque_rms_nm"][j] for j in (1, 2))
        bal = max(run.metrics["force_balance_ratio"][1:3])
        self.status.value = (
            f"push {self.slider.value:.1f} N &rarr; contact torque Joint2 {j2:.2f} Nm, "
            f"Joint3 {j3:.2f} Nm; RMS(&tau;<sub>l</sub>+&tau;<sub>f</sub>) / RMS(J<sup>T</sup>F) "
            f"&le; {bal:.3f}; simulated {self.duration:.0f} s in {wall:.2f} s"
        )
        self.output.clear_output(wait=True)
        with self.output:
            fig = plot_force_balance(run)
            display(fig)
            plt.close(fig)
