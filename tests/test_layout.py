"""The package's plan, checked: every module sits in a package by concern, and every import runs
downward, to the same package or one below it (no cycle, no import from a floor above)."""

from __future__ import annotations

import ast
from functools import cache
from pathlib import Path

import bimode_edu

PACKAGE = Path(bimode_edu.__file__).parent
#: The floors, bottom up; a module may import from its own package and those before it.
FLOORS = ["runtime", "control", "task", "data", "learning", "evaluation", "plots", "ui"]
FLOORS += ["exercises", "experiment", "cli"]


def _floor(module: str) -> int:
    return FLOORS.index(module.split(".")[0])


@cache
def _imports() -> dict[str, set[str]]:
    """Every module (dotted, below bimode_edu) and the package modules it imports, lazily or not."""
    out = {}
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE).with_suffix("")
        name = ".".join(rel.parts).removesuffix(".__init__")
        if name == "__init__":
            continue
        here = name.split(".")[:-1] if path.name != "__init__.py" else name.split(".")
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level:
                base = here[: len(here) - node.level + 1] if node.level > 1 else here
                if node.module:
                    found.add(".".join([*base, node.module]))
                else:  # ``from . import a, b``: modules a and b, or names of the package
                    for alias in node.names:
                        module = [*base, alias.name]
                        where = PACKAGE.joinpath(*module)
                        is_module = where.with_suffix(".py").is_file() or where.is_dir()
                        if is_module or base:  # (bimode_edu's own names: its version)
                            found.add(".".join(module if is_module else base))
            elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("bimode_edu."):
                found.add(node.module.removeprefix("bimode_edu."))
        out[name] = found
    return out


def test_every_module_is_in_a_package_by_concern():
    for m in _imports():
        assert m.split(".")[0] in FLOORS, f"{m}: not in a package by concern"
        assert "." in m or m in FLOORS, f"{m}: a module beside the packages"


def test_every_import_runs_downward():
    upward = []
    for module, targets in _imports().items():
        for target in targets:
            if _floor(target) > _floor(module):
                upward.append(f"{module} imports {target}")
    assert not upward, upward


def test_there_is_no_cycle():
    modules = _imports()
    graph = {m: {t for t in ts if t in modules} for m, ts in modules.items()}
    seen, stack = set(), []

    def visit(m: str) -> None:
        if m in stack:
            raise AssertionError(" -> ".join([*stack[stack.index(m) :], m]))
        if m in seen:
            return
        stack.append(m)
        for t in graph.get(m, ()):
            visit(t)
        stack.pop()
        seen.add(m)

    for m in graph:
        visit(m)
