"""Every published file is checked when read, before any work (runtime.records and
learning.policy.check_published): a damaged explorer grid, evaluation, study ``runs.json`` or
index is refused in one line naming the file, the key and the value, and nothing is written; the
writer applies the same checks, so nothing it publishes is refused by its own reader."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import pytest

from bimode_edu.cli import main
from bimode_edu.learning import policy as policy_module
from bimode_edu.learning.policy import INDEX_FILE, check_published, publish

ROOT = Path(__file__).resolve().parents[1] / "book" / "results"


@pytest.fixture()
def copy(tmp_path, monkeypatch):
    """A copy of the published cpu run and study, which the package reads instead of the
    checkout's; every long piece of work fails loudly, so a refusal is seen to come first."""
    roots = []
    for name in ("cpu", "cpu-study"):
        target = tmp_path / "published" / name
        shutil.copytree(ROOT / name / "policies", target)
        roots.append(target)
    from bimode_edu.experiment import reproduce, study

    monkeypatch.setattr(policy_module, "published_dirs", lambda preset: roots)
    monkeypatch.setattr(study, "published_dirs", lambda preset: roots)

    def started(*args, **kwargs):
        raise AssertionError("work started before the published files were checked")

    monkeypatch.setattr(reproduce, "_run", started)
    monkeypatch.setattr(study, "ensure_dataset", started)
    return roots


def _rehash(root: Path, file: str, kind: str) -> None:
    """Make the index agree with a changed file again (as a careless edit would)."""
    index = json.loads((root / INDEX_FILE).read_text())
    path = root / "evaluations" / file if kind == "evaluations" else root / file
    index[kind][file] = hashlib.sha256(path.read_bytes()).hexdigest()
    (root / INDEX_FILE).write_text(json.dumps(index))


def _refusal(argv: list[str], capsys) -> str:
    assert main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    return lines[0]


REPRODUCE = ["reproduce", "--preset", "cpu", "--seeds", "3", "--published-evaluations"]
STUDY = ["reproduce", "--study", "--study-seeds", "3", "--published-evaluations"]


def test_the_committed_published_files_all_pass_their_checks():
    assert check_published("cpu") > 100


def test_a_nan_in_the_explorer_grid_is_named_before_any_work(copy, tmp_path, capsys):
    cpu = copy[0]
    path = next((cpu / "evaluations").glob("*-explorer.json"))
    data = json.loads(path.read_text())
    data["points"]["0,0"]["press"][12] = float("nan")
    path.write_text(json.dumps(data))
    _rehash(cpu, path.name, "evaluations")
    out = tmp_path / "out"
    line = _refusal([*REPRODUCE, "--out", str(out)], capsys)
    assert line == (
        f'bimode-edu reproduce: error: {path}: points["0,0"].press[12] = NaN; expected a finite '
        "number"
    )
    assert not out.exists()  # no figure left behind


def test_runs_json_without_its_policies_is_named(copy, tmp_path, capsys):
    study = copy[1]
    runs = study / "runs.json"
    runs.write_text(json.dumps({"format": "bimode-edu-study/1"}))
    _rehash(study, "runs.json", "files")
    line = _refusal([*STUDY, "--out", str(tmp_path / "out")], capsys)
    assert line == f"bimode-edu reproduce: error: {runs}: no policies; expected an object"


def test_a_run_whose_seed_is_not_a_number_is_named(copy, tmp_path, capsys):
    study = copy[1]
    runs = study / "runs.json"
    record = json.loads(runs.read_text())
    label = next(iter(record["policies"]))
    record["policies"][label]["seed"] = "zero"
    runs.write_text(json.dumps(record))
    _rehash(study, "runs.json", "files")
    line = _refusal([*STUDY, "--out", str(tmp_path / "out")], capsys)
    assert line == (
        f'bimode-edu reproduce: error: {runs}: policies["{label}"].seed = "zero"; expected '
        "an integer >= 0"
    )


def test_runs_json_changed_without_its_index_is_refused_by_its_hash(copy, tmp_path, capsys):
    study = copy[1]
    runs = study / "runs.json"
    record = json.loads(runs.read_text())
    label = next(iter(record["policies"]))
    record["policies"][label]["seed"] = 4
    runs.write_text(json.dumps(record, indent=2))
    line = _refusal([*STUDY, "--out", str(tmp_path / "out")], capsys)
    assert line == (
        f"bimode-edu reproduce: error: {runs}: its SHA-256 does not match "
        f"{study / INDEX_FILE}'s: altered or damaged"
    )


def test_a_truncated_evaluation_names_its_file(copy, tmp_path, capsys):
    cpu = copy[0]
    path = sorted((cpu / "evaluations").glob("*-grid.json"))[0]
    path.write_text(path.read_text()[:500])
    _rehash(cpu, path.name, "evaluations")
    line = _refusal([*REPRODUCE, "--out", str(tmp_path / "out")], capsys)
    assert line.startswith(
        f"bimode-edu reproduce: error: {path}: not valid JSON (truncated or damaged: "
    )


def test_an_index_without_its_policies_is_named(copy, tmp_path, capsys):
    index = copy[0] / INDEX_FILE
    record = json.loads(index.read_text())
    del record["policies"]
    index.write_text(json.dumps(record))
    line = _refusal([*REPRODUCE, "--out", str(tmp_path / "out")], capsys)
    assert line == (
        f"bimode-edu reproduce: error: {index}: policies = None; expected an object of policies"
    )


def test_an_evaluation_with_a_nan_mde_on_a_line_is_not_published(tmp_path):
    """The writer refuses what its reader would: an MDE that is not a number where the axis has
    a line (NaN means "no line", and then the axis says why)."""
    src = sorted((ROOT / "cpu" / "policies" / "evaluations").glob("*-grid.json"))[0]
    record = json.loads(src.read_text())
    record["axes"]["physical"]["mde"] = float("nan")
    target = tmp_path / "policies"
    with pytest.raises(ValueError) as err:
        publish({}, target, {src.name: record})
    assert str(err.value) == (
        f"{target / 'evaluations' / src.name}: axes.physical.mde = NaN; expected a finite "
        "number >= 0"
    )
    assert not (target / "evaluations" / src.name).exists()
    record["axes"]["physical"].update(line=None, note="no trial of level 1 completed 3 strokes")
    publish({}, target, {src.name: record})  # an axis without a line: NaN, said why
    policy_module.read_listed(target, src.name)
