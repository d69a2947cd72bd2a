"""How long each notebook takes a student (``bimode-edu bench --notebooks``).

Every notebook in a folder (the checkout's ``notebooks/``, exercises blank, as a student opens
them) is executed top to bottom in full mode, as JupyterLab's "Run All" would, twice: from an
empty cache of its own (a student who opens this notebook first: it collects the demonstrations
it needs and installs the published policies) and then from the warm cache the first pass left.
Wall time per notebook in seconds, kernel start included; the machine is named with the figures.
"""

from __future__ import annotations

import os
import platform
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from ..runtime.cache import CACHE_ENV
from ..runtime.settings import QUICK_ENV


def machine() -> str:
    """The processor and its core count, as the figures should name it."""
    name = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{name}, {os.cpu_count()} cores, {platform.system()}"


def run_notebook(path: Path, cache: Path, timeout_s: int = 1800) -> float:
    """Execute the notebook at ``path`` in full mode with the cache ``cache``; its wall time (s).
    A failing cell raises nbclient's error naming the cell."""
    import nbformat
    from nbclient import NotebookClient

    from ..ui.kernels import QuietKernelManager

    nb = nbformat.read(path, as_version=4)
    env = {k: v for k, v in os.environ.items() if k != QUICK_ENV}
    env.update({CACHE_ENV: str(cache), "MPLBACKEND": "Agg"})
    client = NotebookClient(
        nb,
        timeout=timeout_s,
        kernel_name="python3",
        kernel_manager_class=QuietKernelManager,
        resources={"metadata": {"path": str(path.parent)}},
    )
    start = time.perf_counter()
    client.execute(env=env)
    return time.perf_counter() - start


def notebook_times(
    folder: Path, say: Callable[[str], None] | None = None
) -> dict[str, dict[str, float]]:
    """{notebook: {"empty_cache_s": ..., "warm_s": ...}} for every ``*.ipynb`` in ``folder``."""
    say = say or (lambda line: None)
    notebooks = sorted(Path(folder).glob("[0-9]*.ipynb"))
    if not notebooks:
        raise ValueError(f"{folder}: no numbered notebooks (01_*.ipynb, ...) in it")
    times: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory(prefix="bimode-notebook-times-") as tmp:
        for nb in notebooks:
            cache = Path(tmp) / nb.stem
            cold = run_notebook(nb, cache)
            say(f"{nb.name}: {cold:.0f} s from an empty cache")
            warm = run_notebook(nb, cache)
            say(f"{nb.name}: {warm:.0f} s from a warm cache")
            times[nb.name] = {"empty_cache_s": round(cold, 1), "warm_s": round(warm, 1)}
    return times


def markdown_table(times: dict[str, dict[str, float]], where: str) -> str:
    """The teaching page's table of the figures, with where they were measured."""
    rows = [
        "| notebook | from an empty cache | warm cache |",
        "|---|--:|--:|",
        *(
            f"| `{Path(name).stem}` | {t['empty_cache_s']:.0f} s | {t['warm_s']:.0f} s |"
            for name, t in times.items()
        ),
    ]
    total_cold = sum(t["empty_cache_s"] for t in times.values())
    total_warm = sum(t["warm_s"] for t in times.values())
    rows.append(f"| all {len(times)} | {total_cold:.0f} s | {total_warm:.0f} s |")
    return "\n".join(rows) + f"\n\nMeasured with `bimode-edu bench --notebooks` on {where}.\n"
