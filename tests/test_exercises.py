"""The exercises: every reference solution passes its check, every blank says "not done yet",
every plausible wrong answer (a mutant) is rejected with a message naming the case, expected
against got, and a hint; the notebooks hold the exercises as ``exercises.cells`` writes them; and a
newcomer's wrong then right answer in a real kernel gives a failure, then a pass."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bimode_edu.exercises import EXERCISES, check
from bimode_edu.exercises.cells import CELLS
from bimode_edu.exercises.notebooks import (
    exercise_cells,
    exercise_source,
    prompt_markdown,
    solve_notebook,
)
from bimode_edu.task.metrics import Line

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def _solution(eid: str):
    """The reference solution's function (implement) or answer (predict, explore)."""
    ns = {"np": np}
    exec(CELLS[eid].solution, ns)
    defined = [v for k, v in ns.items() if k not in ("np", "__builtins__")]
    return defined[-1]


IMPLEMENT = [e for e, x in EXERCISES.items() if x.kind == "implement"]


def test_at_least_twenty_exercises_in_every_notebook_and_of_every_kind():
    assert len(EXERCISES) >= 20 and set(EXERCISES) == set(CELLS)
    per_notebook = {eid.split(".")[0] for eid in EXERCISES}
    assert per_notebook == {str(n) for n in range(1, 9)}
    assert {x.kind for x in EXERCISES.values()} == {"implement", "predict", "explore"}


@pytest.mark.parametrize("eid", IMPLEMENT)
def test_every_reference_solution_passes_and_every_blank_is_not_done(eid):
    assert check(eid, _solution(eid)).passed, check(eid, _solution(eid))

    def blank(*args, **kwargs):
        raise NotImplementedError

    result = check(eid, blank)
    assert result.status == "not done" and "not done yet" in str(result)


def _m(source: str):
    ns = {"np": np}
    exec(source, ns)
    return next(v for k, v in ns.items() if callable(v) and k != "np")


#: Plausible wrong answers, at least one per implement exercise: each must be rejected.
MUTANTS = {
    "1.1": [
        (
            "velocity sign",
            "def f(lp, th, g, dt):\n a=1/(1+g*dt); lp=a*lp+(1-a)*th\n return lp, g*(lp-th)",
        ),
        ("forward Euler", "def f(lp, th, g, dt):\n lp=lp+g*dt*(th-lp)\n return lp, g*(th-lp)"),
    ],
    "1.2": [
        (
            "observer sign",
            "def f(lp,u,v,jn,g,dt):\n a=1/(1+g*dt); m=jn*g*v\n lp=a*lp+(1-a)*(u+m)\n return lp, lp+m",
        ),
        ("no momentum", "def f(lp,u,v,jn,g,dt):\n a=1/(1+g*dt)\n lp=a*lp+(1-a)*u\n return lp, lp"),
    ],
    "1.3": [
        (
            "force sign",
            "def f(kp,kd,kf,tl,tf,vl,vf,ul,uf,d):\n return kp*(tl-tf)+kd*(vl-vf)+kf*(ul+uf)+d",
        ),
        (
            "pushed away",
            "def f(kp,kd,kf,tl,tf,vl,vf,ul,uf,d):\n return kp*(tf-tl)+kd*(vf-vl)-kf*(ul+uf)+d",
        ),
    ],
    "2.1": [
        (
            "no hysteresis",
            "def f(t, x):\n mid=(x.max()+x.min())/2\n s=np.sign(x-mid)\n return int(np.sum(np.diff(s)<0))",
        ),
        (
            "no minimum swing",
            "def f(t, x):\n mid=(x.max()+x.min())/2\n h=0.25*(x.max()-x.min())/2\n side,n=-1,0\n for v in x:\n  if side<0 and v>mid+h: side=1\n  elif side>0 and v<mid-h: side=-1; n+=1\n return n",
        ),
    ],
    "3.1": [
        (
            "mean, not median",
            "def f(t, p, b):\n return float(np.mean([p[(t>=s)&(t<e)].mean(axis=0) for s,e in zip(b[:-1],b[1:])]))",
        ),
        (
            "median over joints",
            "def f(t, p, b):\n return float(np.mean([np.median(p[(t>=s)&(t<e)].mean(axis=1)) for s,e in zip(b[:-1],b[1:])]))",
        ),
    ],
    "3.2": [
        (
            "line through every trial",
            "def f(x, y):\n x,y=np.asarray(x,float),np.asarray(y,float)\n a,b=np.polyfit(x,y,1)\n return a,b,y.max()-y.min()",
        ),
        (
            "R as std",
            "def f(x, y):\n x,y=np.asarray(x,float),np.asarray(y,float)\n u=np.unique(x); m=[y[x==v].mean() for v in u]\n a,b=np.polyfit(u,m,1)\n return a,b,y.std()",
        ),
    ],
    "3.3": [
        ("no square root", "def f(a,b,c,d,R):\n return ((a-c)/R)**2+((b-d)/R)**2"),
        ("original normaliser", "def f(a,b,c,d,R):\n return np.sqrt(((a-c)/a)**2+((b-d)/b)**2)"),
    ],
    "4.1": [("scale, not 1 + scale", "def f(x, s, c):\n return x*c[:,None]+s[:,None]")],
    "4.3": [("DiT's alpha gate", "def f(h, b, a):\n return h+a[:,None]*b")],
    "5.1": [
        (
            "mean, not median",
            "def f(z, y):\n z,y=np.asarray(z,float),np.asarray(y,float)\n return np.array([[z[y[:,s]==v,s].mean() for v in (0,0.5,1)] for s in range(2)])",
        ),
        (
            "the other axis's labels",
            "def f(z, y):\n z,y=np.asarray(z,float),np.asarray(y,float)\n return np.array([[np.median(z[y[:,1-s]==v,s]) for v in (0,0.5,1)] for s in range(2)])",
        ),
    ],
    "5.2": [
        (
            "off by one",
            "def f(L, t, k):\n a=t+np.arange(k)\n return L[np.minimum(a,len(L)-1)], a>=len(L)",
        )
    ],
    "6.1": [
        (
            "newest weighed most",
            "def f(p, m):\n w=np.exp(-m*np.arange(len(p)))[::-1]\n return (w[:,None]*p).sum(0)/w.sum()",
        )
    ],
    "6.2": [
        (
            "nearest level",
            "def f(c, y):\n return float(c[int(np.argmin(np.abs(np.array([0,0.5,1])-y)))])",
        )
    ],
    "7.2": [
        (
            "factors swapped",
            "def f(v, fac):\n has={'use_zu':{'decoder-conditioned','bimode'},'decoder_conditioning':{'baseline','decoder-conditioned'}}[fac]\n return float(np.mean([x for k,x in v.items() if k in has])-np.mean([x for k,x in v.items() if k not in has]))",
        )
    ],
    "8.1": [
        ("relative to the policy", "def f(a,b,c,d):\n return abs(a-c)/abs(c), abs(b-d)/abs(d)")
    ],
}


def test_every_implement_exercise_keeps_a_mutant():
    assert set(MUTANTS) == set(IMPLEMENT)


@pytest.mark.parametrize(
    ("eid", "name", "source"), [(e, n, s) for e, ms in MUTANTS.items() for n, s in ms]
)
def test_every_mutant_is_rejected_with_the_case_expected_got_and_a_hint(eid, name, source):
    result = check(eid, _m(source))
    assert result.status == "fail", f"{eid}: the mutant '{name}' passed"
    text = str(result)
    assert text.startswith(f"✗ Exercise {eid}") and "Hint:" in text, text
    assert ("expected" in text and "got" in text) or "raised" in text, text
    assert "Traceback" not in text


def test_an_answer_that_raises_is_a_failure_naming_the_case_not_a_traceback():
    def broken(lp, theta, g, dt):
        return lp / 0 + theta["x"]

    result = check("1.1", broken)
    assert result.status == "fail" and "your function raised ZeroDivisionError" in str(result)
    assert "on a first step from rest" in str(result)


# --- predict and explore: compared with what the notebook measured ----------------------------------
class _Episode:
    def __init__(self, y_temp: float, temporal: float) -> None:
        self.y_temp, self.features = y_temp, {"temporal": temporal}


def _response(press_at):
    directive = [0.0, 0.25, 0.5, 0.75, 1.0]
    return {
        "physical": {
            "curves": {"0.5": {"directive": directive, "mean": [press_at(y) for y in directive]}}
        }
    }


def _table(bimode: float, baseline: float) -> dict:
    def row(name, v):
        return {"configuration": name, "temporal": {"mde": {"mean": v}}}

    return {"rows": [row("bimode", bimode), row("baseline", baseline)]}


MEASURED = {
    "1.4": ({"cutoff_rad_s": [20, 150], "tracking_rms_rad": [0.004, 0.001]}, "sweep", "rises"),
    "2.2": (_Episode(0.25, 5.1), "episode", 3.0),
    "4.2": (0.0, "measured", 0.5),
    "6.3": (_response(lambda y: 0.05 + 0.7 * y), "response", 0.9),
    "7.1": (
        {
            "baseline": {"shift": 0.2},
            "no-zu": {"shift": 0.0},
            "decoder-conditioned": {"shift": 0.1},
            "bimode": {"shift": 0.0},
        },
        "mismatch",
        {"bimode"},
    ),
    "8.2": (
        {"temporal": Line(-4.0, 6.0, (0, 0.5, 1), (6, 4, 2), 4.6, (5, 5, 5))},
        "reference",
        4.0,
    ),
    "8.3": (_table(0.087, 0.134), "table", "no"),
}
#: Where a solution finds the measurement, when the notebook names it otherwise than the check.
NOTEBOOK_NAME = {"8.3": "record", "6.3": "responses"}


@pytest.mark.parametrize("eid", sorted(MEASURED))
def test_predict_and_explore_compare_with_the_measurement(eid):
    measured, name, wrong = MEASURED[eid]
    assert EXERCISES[eid].kind in ("predict", "explore")
    variable = NOTEBOOK_NAME.get(eid, name)
    ns = {"np": np, variable: [measured] if eid == "6.3" else measured}
    exec(CELLS[eid].solution, ns)
    answer = ns[CELLS[eid].stub.split("=")[0].strip()]
    assert check(eid, answer, **{name: measured}).passed, check(eid, answer, **{name: measured})
    wrong_result = check(eid, wrong, **{name: measured})
    assert wrong_result.status == "fail" and "Hint:" in str(wrong_result), wrong_result
    assert check(eid, ..., **{name: measured}).status == "not done"  # the stub as committed
    assert check(eid, answer, **{name: None}).status == "not done"  # measurement not run yet


def test_the_notebooks_hold_every_exercise_as_its_cells_write_it():
    found = {}
    for path in NOTEBOOKS:
        nb = json.loads(path.read_text())
        sources = ["".join(c["source"]) for c in nb["cells"]]
        for eid, cell in exercise_cells(nb):
            found[eid] = path.name
            assert "".join(cell["source"]) == exercise_source(eid, solved=False), (path.name, eid)
            assert path.name.startswith(f"0{eid.split('.')[0]}_"), (path.name, eid)
            i = nb["cells"].index(cell)
            assert sources[i - 1].endswith(prompt_markdown(eid)), (path.name, eid)  # its prompt
            if EXERCISES[eid].kind == "predict":  # its check after the measuring cell
                later = [c for c in nb["cells"][i + 2 :] if c["metadata"].get("exercise_check")]
                assert "".join(later[0]["source"]) == CELLS[eid].check, (path.name, eid)
    assert set(found) == set(EXERCISES)


def test_the_solved_notebooks_swap_each_stub_for_its_solution():
    nb = json.loads(NOTEBOOKS[0].read_text())
    solved = solve_notebook(nb)
    for eid, cell in exercise_cells(solved):
        assert "".join(cell["source"]) == exercise_source(eid, solved=True)
        assert CELLS[eid].solution in exercise_source(eid, solved=True)
        assert "hide-input" in cell["metadata"]["tags"]  # the book folds the solution away


def test_a_wrong_then_a_right_answer_in_a_kernel(tmp_path):
    """As a newcomer would in notebook 01: its first exercise's cell, answered wrongly, then
    rightly, executed by a real kernel."""
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = json.loads(NOTEBOOKS[0].read_text())
    eid, cell = next(exercise_cells(nb))
    stub = "".join(cell["source"])
    wrong = stub.replace(
        "    raise NotImplementedError  # your code here",
        "    a = 1.0 / (1.0 + g * dt)\n    lp = a * lp + (1.0 - a) * theta\n    return lp, g * (lp - theta)",
    )
    right = CELLS[eid].solution + "\n\n" + CELLS[eid].check
    cells = [
        nbformat.v4.new_code_cell("import numpy as np\nfrom bimode_edu.exercises import check"),
        nbformat.v4.new_code_cell(wrong),
        nbformat.v4.new_code_cell(right),
    ]
    run = nbformat.v4.new_notebook(cells=cells)
    nbclient.NotebookClient(run, timeout=120, kernel_name="python3").execute()

    def shown(c):
        return "".join(o.get("data", {}).get("text/plain", "") for o in c.outputs)

    assert "✗ Exercise 1.1" in shown(run.cells[1]) and "expected 0.566, got -0.566" in shown(
        run.cells[1]
    )
    assert "Hint:" in shown(run.cells[1])
    assert "✓ Exercise 1.1" in shown(run.cells[2])


def _names(source: str) -> tuple[set[str], set[str]]:
    """(names the code reads, names it binds), from its syntax tree."""
    import ast

    tree = ast.parse(source)
    read, bound = set(), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            (read if isinstance(node.ctx, ast.Load) else bound).add(node.id)
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            bound.add(node.name)
        elif isinstance(node, ast.arg):
            bound.add(node.arg)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            bound.update((a.asname or a.name).split(".")[0] for a in node.names)
    return read, bound


def test_every_solution_reads_only_what_the_cells_above_it_define():
    """The solved notebook runs top to bottom: a solution that reads a later cell's variable (as
    8.3's once read the table it came before) fails the book's build, not the quick tests."""
    import builtins

    for path in NOTEBOOKS:
        nb = solve_notebook(json.loads(path.read_text()))
        defined = set(dir(builtins))
        for cell in nb["cells"]:
            if cell["cell_type"] != "code":
                continue
            source = "".join(cell["source"])
            if cell["metadata"].get("exercise"):
                read, bound = _names(source)
                missing = read - bound - defined
                assert not missing, (path.name, cell["metadata"]["exercise"], sorted(missing))
            defined |= _names(source)[1]
