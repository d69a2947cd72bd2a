"""The explorers under a notebook runner: a cell that builds or moves one ends with its kernel.

nbclient (nbmake, the book's build) mimics an Output widget's frontend by sending the kernel a
message on the shell socket it is polling for the cell's reply; a reply that arrived just before
that send loses its wake-up, and the cell then lasts exactly its timeout (jupyter/nbclient#312).
The book's notebook 01 lost 300 s so on a cold, busy build. Here the runner is made slow on each
output it records, as a loaded machine makes it, which opens that window on every such cell.
"""

from __future__ import annotations

import ast
import time
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT_S = 60  # the cells below take a few seconds; a lost reply would take all of this


class _LoadedClient(NotebookClient):
    """A runner that is late on each output it records (as on a busy machine) and records, per
    cell, its wall time and the messages it sent the kernel on the shell socket."""

    delay_s = 0.3
    outputs = ("stream", "display_data", "update_display_data", "execute_result", "error")

    async def async_execute_cell(self, cell, cell_index, *args, **kwargs):
        sent: list[str] = []
        send = self.kc.shell_channel.send
        self.kc.shell_channel.send = lambda msg: (sent.append(msg["msg_type"]), send(msg))[1]
        start = time.monotonic()
        try:
            return await super().async_execute_cell(cell, cell_index, *args, **kwargs)
        finally:
            self.kc.shell_channel.send = send
            cell.metadata["measured"] = {"wall_s": time.monotonic() - start, "sent": sent}

    def process_message(self, msg, cell, cell_index):
        if msg["msg_type"] in self.outputs:
            time.sleep(self.delay_s)  # blocks the loop: the cell's reply arrives meanwhile
        return super().process_message(msg, cell, cell_index)


def _run(*sources: str) -> list[dict]:
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(s) for s in sources])
    _LoadedClient(nb, timeout=TIMEOUT_S, kernel_name="python3", cwd=str(ROOT)).execute()
    return [c.metadata["measured"] for c in nb.cells]


def test_an_explorer_cell_ends_with_its_kernel_on_a_slow_runner():
    cells = _run(
        "from bimode_edu.ui.widgets import PushExplorer\n"
        "explorer = PushExplorer(push=2.0, duration=2.0)\nexplorer",
        "explorer.slider.value = 4.0\nassert explorer.runs == 2\n"
        "assert bytes(explorer.figure.value).startswith(b'\\x89PNG')",
    )
    for i, cell in enumerate(cells):
        # The runner answers nothing: only the cell's own execute_request went to the kernel.
        assert cell["sent"] == ["execute_request"], (i, cell["sent"])
        assert cell["wall_s"] < TIMEOUT_S / 2, (i, cell["wall_s"])


def test_no_module_or_notebook_captures_output_in_an_output_widget():
    """The cause, checked where it would come back: no ``widgets.Output`` in the library's code
    or in a notebook's cells (``interact`` builds one too)."""
    sources = {p.name: p.read_text() for p in (ROOT / "bimode_edu").glob("*.py")}
    for path in (ROOT / "notebooks").glob("*.ipynb"):
        nb = nbformat.read(path, as_version=4)
        sources[path.name] = "\n".join(c.source for c in nb.cells if c.cell_type == "code")
    found = []
    for name, source in sources.items():
        try:
            tree = ast.parse(source)
        except SyntaxError:  # a notebook cell with shell or magic lines: fall back to text
            found += [name for word in ("Output(", "interact(") if word in source]
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute | ast.Name):
                word = node.attr if isinstance(node, ast.Attribute) else node.id
                if word in ("Output", "interact", "interactive", "interact_manual"):
                    found.append(f"{name}: {word} (line {node.lineno})")
    assert not found, found


@pytest.mark.parametrize("view", ["static", None])
def test_the_directive_sliders_redraw_as_values(view):
    from bimode_edu.ui.widgets import WipingExplorer

    w = WipingExplorer(y_temp=1.0, y_phys=0.0, view=view)
    try:
        first = bytes(w.plot.value)
        assert first.startswith(b"\x89PNG")
        w.speed.value = 0.0
        assert bytes(w.plot.value).startswith(b"\x89PNG") and bytes(w.plot.value) != first
        assert ("srcdoc=" in w.scene_view.value) == (view == "static")
    finally:
        w.close()
