"""ipywidgets controls that re-run a simulation and redraw (thin callbacks; the library works).

Every redraw sets a widget's *value* (the figure as PNG bytes in an ``Image``, the 3-D view as
HTML); none captures output in a ``widgets.Output``. A notebook runner (nbclient: nbmake, the
book's build) stands in for an Output widget's frontend and answers each capture with a message
on the kernel's shell socket while it waits on that socket for the cell's reply; when the reply
has just arrived, that send swallows its wake-up and the runner sleeps until the cell's timeout
(jupyter/nbclient#312). Values need no answer, so a cell ends when the kernel is done.
"""

from __future__ import annotations

import io
import time

import ipywidgets as widgets
import matplotlib.pyplot as plt

from ..control.teleop import TeleopRun, press
from ..plots.teleop import plot_force_balance


def figure_png(fig) -> bytes:
    """A matplotlib figure as PNG bytes, drawn as the inline backend draws it; frees the figure."""
    buffer = io.BytesIO()
    try:
        fig.savefig(buffer, format="png", bbox_inches="tight")
    finally:
        plt.close(fig)
    return buffer.getvalue()


class PushExplorer(widgets.VBox):
    """A slider for the operator's push (N) on the leader; each release re-runs ``teleop.press``.

    ``last_run`` holds the latest :class:`TeleopRun`, ``runs`` counts the simulations made.
    """

    def __init__(self, push: float = 2.0, duration: float = 3.0) -> None:
        self.duration = duration
        self.slider = widgets.FloatSlider(
            value=push,
            min=0.0,
            max=6.0,
            step=0.5,
            description="push (N)",
            continuous_update=False,
            readout_format=".1f",
        )
        self.status = widgets.HTML()
        self.figure = widgets.Image(format="png")
        self.last_run: TeleopRun | None = None
        self.runs = 0
        super().__init__([self.slider, self.status, self.figure])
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
        self.figure.value = figure_png(plot_force_balance(run))


class _DirectiveSliders(widgets.VBox):
    """Speed and force sliders (directives y_temp, y_phys) and a seed; each release calls
    :meth:`run`, which simulates a trial and returns (record, status line, figure), and the
    display is redrawn: status, plot and (``view``) the 3-D scene of the record.

    ``view="live"`` shows the meshcat server's viewer (JupyterLab with a running kernel; each run
    re-animates it in place), ``"static"`` embeds a self-contained animation in the output (works
    without a kernel, but puts megabytes into the notebook per run), ``None`` no 3-D view.
    ``runs`` counts the trials simulated.
    """

    def __init__(
        self,
        *,
        y_temp: float = 0.5,
        y_phys: float = 0.5,
        seed: int = 0,
        view: str | None = "live",
        fps: float = 15.0,
    ) -> None:
        from ..task.directives import check_directive

        if view not in ("static", "live", None):
            raise ValueError(f"view = {view!r}: expected 'static', 'live' or None")
        check_directive("y_temp", y_temp)
        check_directive("y_phys", y_phys)
        self.view, self.fps = view, fps
        common = dict(min=0.0, max=1.0, step=0.05, continuous_update=False, readout_format=".2f")
        self.speed = widgets.FloatSlider(value=y_temp, description="speed y_temp", **common)
        self.force = widgets.FloatSlider(value=y_phys, description="force y_phys", **common)
        self.seed = widgets.BoundedIntText(value=seed, min=0, max=2**31 - 1, description="seed")
        for w in (self.speed, self.force):
            w.style.description_width = "initial"
        self.status = widgets.HTML()
        self.plot = widgets.Image(format="png")
        self.scene_view = widgets.HTML()  # the live viewer's iframe, or the static page's
        self.runs = 0
        self._scene = None
        controls = widgets.HBox([self.speed, self.force, self.seed])
        super().__init__([controls, self.status, self.plot, self.scene_view])
        for w in (self.speed, self.force, self.seed):
            w.observe(self._on_change, names="value")
        self.refresh()

    def _on_change(self, change) -> None:
        self.refresh()

    def run(self, y_temp: float, y_phys: float, seed: int) -> tuple[object, str, object]:
        raise NotImplementedError

    def refresh(self) -> None:
        """Simulate at the sliders' directives and redraw everything."""
        from .viz import WipingScene

        record, status, fig = self.run(
            float(self.speed.value), float(self.force.value), int(self.seed.value)
        )
        self.runs += 1
        self.status.value = status
        self.plot.value = figure_png(fig)
        if self.view is None:
            return
        if self._scene is None:
            self._scene = WipingScene()
            if self.view == "live":
                self.scene_view.value = self._scene.live().data
        self._scene.show_episode(record)
        if self.view == "static":
            self.scene_view.value = self._scene.embed().data

    def close(self) -> None:
        """Close the widget and stop its meshcat server."""
        scene = getattr(self, "_scene", None)  # also called by __del__ of a half-built widget
        if scene is not None:
            scene.close()
            self._scene = None
        super().close()


class WipingExplorer(_DirectiveSliders):
    """Sliders that re-run a *demonstration* (the scripted operator) at the chosen directives;
    ``last_episode`` holds the latest :class:`~bimode_edu.task.episode.Episode`."""

    last_episode = None  # the latest Episode (set by each run, the first one in __init__)

    def run(self, y_temp: float, y_phys: float, seed: int):
        from ..plots.task import plot_episode
        from ..task.episode import run_episode

        start = time.perf_counter()
        ep = run_episode(y_temp, y_phys, seed, fps=self.fps)
        wall = time.perf_counter() - start
        self.last_episode = ep
        status = f"{ep.summary_line()}; simulated {ep.time[-1]:.1f} s in {wall:.2f} s"
        return ep, status, plot_episode(ep)


class DirectiveExplorer(_DirectiveSliders):
    """Sliders for a trained policy: each release runs a closed-loop rollout at that directive
    and shows it against the demonstrations of the nearest level, in plots and in 3-D.

    ``policy`` is a checkpoint path or a :class:`~bimode_edu.learning.policy.TrainedPolicy`;
    ``demos`` the demonstrations (``EpisodeData``) to compare with. ``last_rollout`` holds the
    latest :class:`~bimode_edu.evaluation.rollout.Rollout`. ``precomputed``: the static
    explorer's grid of this policy's rollouts (:func:`~bimode_edu.ui.explorer.ensure_explorer`):
    a move onto one of its points shows that stored rollout at once, then this machine's own
    when it is done (the status line says which is shown). Further keywords go to
    ``run_rollout``.
    """

    def __init__(
        self,
        policy,
        demos=(),
        y_temp: float = 0.5,
        y_phys: float = 0.5,
        seed: int = 0,
        view: str | None = "live",
        fps: float = 15.0,
        precomputed: dict | None = None,
        **rollout_kwargs,
    ) -> None:
        from ..learning.policy import TrainedPolicy

        self.policy = policy if isinstance(policy, TrainedPolicy) else TrainedPolicy(policy)
        self.demos, self.rollout_kwargs = list(demos), rollout_kwargs
        self.precomputed = precomputed
        self.last_rollout = None
        self.shown = None  # what the display shows: "precomputed" or "live"
        super().__init__(y_temp=y_temp, y_phys=y_phys, seed=seed, view=view, fps=fps)

    def refresh(self) -> None:
        """Show the stored rollout of this point, if the grid has one, then run this one."""
        from ..plots.rollout import plot_stored_point
        from .explorer import START_SEED, nearest_demonstration, point_of

        yt, yp, seed = float(self.speed.value), float(self.force.value), int(self.seed.value)
        point = None if self.precomputed is None else point_of(self.precomputed, yt, yp)
        if point is not None and seed == START_SEED:
            f = point["features"]
            self.status.value = (
                f"<b>showing the published rollout</b> at ({yt:g}, {yp:g}) from start pose "
                f"{seed} (precomputed): {f['strokes']} strokes, {f['temporal'] or float('nan'):.2f}"
                f" s each, physical feature {f['physical'] or float('nan'):.3f} Nm; "
                "running this machine's rollout..."
            )
            demo = nearest_demonstration(self.precomputed, yt, yp)
            self.plot.value = figure_png(plot_stored_point(point, demo))
            self.shown = "precomputed"
        super().refresh()
        self.status.value = "<b>this machine's rollout (live):</b> " + self.status.value
        self.shown = "live"

    def run(self, y_temp: float, y_phys: float, seed: int):
        from ..evaluation.rollout import run_rollout
        from ..plots.rollout import nearest_demonstrations, plot_rollout

        start = time.perf_counter()
        r = run_rollout(self.policy, y_temp, y_phys, seed, fps=self.fps, **self.rollout_kwargs)
        wall = time.perf_counter() - start
        self.last_rollout = r
        f = r.features
        stop = f"; safety stop at {r.safety_stop:.2f} s" if r.safety_stop is not None else ""
        status = (
            f"z_c = ({r.z_c[0]:+.2f}, {r.z_c[1]:+.2f}); {f['strokes']} strokes, "
            f"{f['temporal']:.2f} s each; physical feature {f['physical']:.3f} Nm; ink wiped "
            f"{100 * r.wiped_fraction:.0f} %; {'success' if r.success else 'no success'}{stop}; "
            f"simulated {r.time[-1]:.1f} s in {wall:.2f} s wall"
        )
        return r, status, plot_rollout(r, nearest_demonstrations(self.demos, y_temp, y_phys))
