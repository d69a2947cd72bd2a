"""The Table II analogue: the four configurations' evaluations, aggregated over training seeds,
as JSON and markdown, beside the paper's Table II (reported values, for comparison only)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from ..learning.model import CONFIGURATIONS

#: The configurations' names as the paper's Table II prints them, in its order.
DISPLAY_NAMES = {
    "baseline": "Baseline (ACT-based)",
    "no-zu": "No z_u",
    "decoder-conditioned": "Decoder conditioned",
    "bimode": "Bi-MoDe",
}


def _paper_row(physical: tuple[float, float], temporal: tuple[float, float]) -> dict:
    """One row of the paper's Table II: (MDE, slope ratio) of each axis; TSR 45/45 in every row."""
    (p_mde, p_slope), (t_mde, t_slope) = physical, temporal
    return {
        "tsr": 1.0,
        "physical": {"mde": p_mde, "slope_ratio": p_slope},
        "temporal": {"mde": t_mde, "slope_ratio": t_slope},
    }


#: The paper's Table II (real robot, 45 rollouts per configuration), as printed.
PAPER_TABLE_II = {
    "baseline": _paper_row(physical=(0.123, 0.896), temporal=(0.161, 1.104)),
    "no-zu": _paper_row(physical=(0.300, 0.754), temporal=(0.093, 1.069)),
    "decoder-conditioned": _paper_row(physical=(0.139, 0.854), temporal=(0.039, 0.959)),
    "bimode": _paper_row(physical=(0.036, 0.968), temporal=(0.116, 1.096)),
}
METRICS = ("mde", "slope_ratio", "mde_original")


def spread(values: Sequence[float]) -> dict:
    """Mean, sample std (0 for one value) and the values themselves; NaN entries are counted
    as missing (``n_missing``) and left out of the mean."""
    v = np.asarray(values, dtype=float)
    ok = v[np.isfinite(v)]
    return {
        "mean": float(ok.mean()) if ok.size else float("nan"),
        "std": float(ok.std(ddof=1)) if ok.size > 1 else (0.0 if ok.size else float("nan")),
        "per_seed": v.tolist(),
        "n_missing": int((~np.isfinite(v)).sum()),
    }


def check_same_reference(evaluations: Mapping[str, Sequence[dict]]) -> dict:
    """The reference lines every evaluation was measured against; they must all be the same
    (one dataset), or a table would compare numbers on different scales."""
    refs = [
        (name, e["reference"], e["dataset_key"]) for name, evs in evaluations.items() for e in evs
    ]
    if not refs:
        raise ValueError("no evaluations: nothing to tabulate")
    first_name, first, key = refs[0]
    for name, ref, k in refs[1:]:
        if k != key or ref != first:
            raise ValueError(
                f"{name} was evaluated against dataset {k} and {first_name} against "
                f"{key}: their reference lines differ; a table needs one dataset"
            )
    return first


def table(
    evaluations: Mapping[str, Sequence[dict]],
    demonstrations: dict | None = None,
    responses: Mapping[str, Sequence[dict]] | None = None,
) -> dict:
    """Table II as a record: per configuration (in the paper's order) its design factors and, for
    TSR and each axis's MDE, slope ratio and original MDE, the mean and std over seeds.
    ``demonstrations``: the demonstrations' own interference (:func:`evaluation.interference`
    of their rows), the floor a policy that copies them would reach. ``responses``: per
    configuration, each seed's :func:`~bimode_edu.evaluation.protocol.directive_response`."""
    reference = check_same_reference(evaluations)
    rows = []
    for name in DISPLAY_NAMES:
        evs = evaluations.get(name)
        if not evs:
            continue
        decoder, zu = CONFIGURATIONS[name]
        row = {
            "configuration": name,
            "label": DISPLAY_NAMES[name],
            "decoder_conditioned": decoder,
            "z_u": zu,
            "train_seeds": [e["train_seed"] for e in evs],
            "rollouts": evs[0]["n"],
            "tsr": spread([e["tsr"] for e in evs]),
            "successes": spread([e["successes"] for e in evs]),
            "three_strokes": spread([e["three_strokes"] for e in evs]),
        }
        for axis in ("physical", "temporal"):
            row[axis] = {m: spread([e["axes"][axis][m] for e in evs]) for m in METRICS}
        row["interference"] = {
            k: spread([e["interference"][k]["fraction"] for e in evs])
            for k in evs[0]["interference"]
        }
        if all("teacher_forced" in e for e in evs):
            row["teacher_forced"] = teacher_forced_summary([e["teacher_forced"] for e in evs])
        row["preset"] = evs[0].get("config", {}).get("preset")
        if responses and responses.get(name):
            row["response"] = response_summary(responses[name])
        rows.append(row)
    return {
        "rows": rows,
        "reference": reference,
        "paper": PAPER_TABLE_II,
        "demonstrations": demonstrations,
    }


def teacher_forced_summary(reports: Sequence[dict]) -> dict:
    """Over seeds (:func:`~bimode_edu.learning.fidelity.teacher_forced_report` of each): the chunk
    displacement ratio at 0.5 s and the L1 error per speed level, the departure's predicted over
    demonstrated displacement per speed command, and the cruise leverage."""
    fidelity = [r["chunk_fidelity"] for r in reports]
    leverage = [r["directive_leverage"] for r in reports]
    levels = list(fidelity[0]["by_speed"])
    commands = list(leverage[0]["temporal"]["departure"]["by_command"])
    return {
        "on": reports[0]["on"],
        "ratio_0.5s": {
            v: spread([f["by_speed"][v]["ratio_0.5s"] for f in fidelity]) for v in levels
        },
        "ratio_0.1s": {
            v: spread([f["by_speed"][v]["ratio_0.1s"] for f in fidelity]) for v in levels
        },
        "l1": spread([f["all"]["l1"] for f in fidelity]),
        "departure_ratio": {
            c: spread([leverage_ratio(x, "temporal", "departure", c) for x in leverage])
            for c in commands
        },
        "press_ratio": {
            c: spread([leverage_ratio(x, "physical", "press", c) for x in leverage])
            for c in commands
        },
        "cruise_leverage": spread([x["temporal"]["cruise"]["leverage"] for x in leverage]),
        "cruise_demonstrated_leverage": leverage[0]["temporal"]["cruise"]["demonstrated_leverage"],
        "cruise_leverage_fraction": spread([_fraction(x, "temporal", "ratio") for x in leverage]),
        "stroke_difference_fraction": spread(
            [_fraction(x, "physical", "difference") for x in leverage]
        ),
    }


#: A teacher-forced ratio whose demonstrated denominator is under this fraction of its axis's
#: largest demonstrated value (over phases and commands) is not shown: on 9 quick-preset
#: demonstrations the standing start moves Joint1 by 0.0002 rad against 0.10 rad in cruise, and
#: a predicted 0.01 over it reads -600. On the 45 demonstrations the smallest is 4 % (the weak
#: press, 0.032 of 0.73 Nm).
NEAR_ZERO_FRACTION = 0.02


def leverage_ratio(leverage: dict, axis: str, kind: str, command: str) -> float:
    """Predicted over demonstrated of one command in one phase, NaN where the demonstrated value
    is near zero (:data:`NEAR_ZERO_FRACTION`): then the ratio is noise over noise."""
    scale = max(
        abs(e["demonstrated"])
        for phase in leverage[axis].values()
        for e in phase["by_command"].values()
        if np.isfinite(e["demonstrated"])
    )
    entry = leverage[axis][kind]["by_command"][command]
    if not abs(entry["demonstrated"]) >= NEAR_ZERO_FRACTION * scale:
        return float("nan")
    return entry["ratio"]


def _fraction(leverage: dict, axis: str, how: str) -> float:
    """Mid-stroke, the top command against the bottom one, predicted as a fraction of
    demonstrated: the ratio of their ratios (speed) or of their differences (force); read from
    the per-command means, so it holds for reports written before the fraction was stored."""
    entry = leverage[axis][LEVERAGE_KIND[axis]]["by_command"]
    lo, hi = entry[min(entry, key=float)], entry[max(entry, key=float)]
    if how == "ratio":
        return (hi["predicted"] / lo["predicted"]) / (hi["demonstrated"] / lo["demonstrated"])
    return (hi["predicted"] - lo["predicted"]) / (hi["demonstrated"] - lo["demonstrated"])


#: The mid-stroke phase of each axis in :func:`~bimode_edu.learning.fidelity.directive_leverage`.
LEVERAGE_KIND = {"temporal": "cruise", "physical": "stroke"}


def response_summary(responses: Sequence[dict]) -> dict:
    """Over seeds (:func:`~bimode_edu.evaluation.protocol.directive_response` of each), per axis:
    the worst point's |error| and the other axis's influence (mean ± std, and the largest, in
    units of R), where each seed's worst point lies, and the curves' means and errors averaged
    over seeds."""
    out = {}
    for axis in responses[0]:
        per_seed = [r[axis] for r in responses]
        first = per_seed[0]
        curves = {}
        for other in first["curves"]:
            means = np.array([r["curves"][other]["mean"] for r in per_seed], dtype=float)
            errors = np.array([r["curves"][other]["error_R"] for r in per_seed], dtype=float)
            curves[other] = {
                "mean": means.mean(axis=0).tolist(),  # NaN where a seed has no point
                "error_R": errors.mean(axis=0).tolist(),
                "reference": first["curves"][other]["reference"],
            }
        worst = [r["worst_error_R"] for r in per_seed]
        influence = [r["worst_other_axis_R"] for r in per_seed]
        out[axis] = {
            "unit": first["unit"],
            "directive": first["directive"],
            "other": first["other"],
            "levels": first["levels"],
            "worst_error_R": spread(worst),
            "worst_error_R_max": float(max(worst)),
            "worst_at": [r["worst_at"] for r in per_seed],
            "worst_other_axis_R": spread(influence),
            "worst_other_axis_R_max": float(max(influence)),
            "curves": curves,
        }
    return out


def teacher_forced_markdown(rows: Sequence[dict]) -> str:
    """Two teacher-forced tables: how chunks move (displacement ratio per speed level, L1), and
    how strongly the commands decide them (departure and press per command, cruise leverage)."""
    rows = [r for r in rows if "teacher_forced" in r]
    if not rows:
        return ""
    first = rows[0]["teacher_forced"]
    levels, commands = list(first["ratio_0.5s"]), list(first["departure_ratio"])

    def table_of(columns: list[str], cells) -> str:
        head = "| Configuration | " + " | ".join(columns) + " |\n|---|" + ":-:|" * len(columns)
        return (
            head
            + "\n"
            + "".join(
                f"| {r['label']} | " + " | ".join(cells(r["teacher_forced"])) + " |\n" for r in rows
            )
        )

    chunks = table_of(
        [f"speed {v}: 0.5 s ratio" for v in levels] + ["L1 (normalised)"],
        lambda t: [_cell(t["ratio_0.5s"][v], 2) for v in levels] + [_cell(t["l1"], 3)],
    )
    head = (
        f"## Teacher-forced chunks ({first['on']} demonstrations)\n\n"
        + chunks
        + "\nPredicted over recorded Joint1 displacement within a chunk (least squares; 1 moves as "
        "demonstrated, 0 is a flat chunk), and the L1 error along the chunk.\n\n"
        + "## Command leverage, teacher-forced (predicted over demonstrated; 1 = as demonstrated)"
        + "\n\n"
    )
    if any(r.get("preset") == "quick" for r in rows):
        return head + (
            "Not shown for the quick preset: its policies train for seconds, so how their chunks "
            "answer a command says nothing of the method (`--preset cpu` measures it).\n"
        )
    blank = [
        f"{what} {c}"
        for what, key in (("departure, speed", "departure_ratio"), ("press, force", "press_ratio"))
        for c in commands
        if all(not np.isfinite(r["teacher_forced"][key][c]["mean"]) for r in rows)
    ]
    demo = first["cruise_demonstrated_leverage"]
    mid = "cruise_leverage_fraction" in first and "stroke_difference_fraction" in first
    leverage = table_of(
        [f"departure, speed {c}" for c in commands]
        + [f"press, force {c}" for c in commands]
        + [f"cruise fast / slow (demonstrations {demo:.2f})"]
        + (["mid-stroke: cruise ratio", "mid-stroke: press difference"] if mid else []),
        lambda t: (
            [_cell(t["departure_ratio"][c], 2) for c in commands]
            + [_cell(t["press_ratio"][c], 2) for c in commands]
            + [_cell(t["cruise_leverage"], 2)]
            + (
                [_cell(t["cruise_leverage_fraction"], 2), _cell(t["stroke_difference_fraction"], 2)]
                if mid
                else []
            )
        ),
    )
    return (
        head
        + leverage
        + (
            f"\n— ({', '.join(blank)}): the demonstrated value is near zero (under "
            f"{NEAR_ZERO_FRACTION:.0%} of the axis's largest), so a ratio over it means nothing.\n"
            if blank
            else ""
        )
        + "\nDeparture: Joint1 displacement over the next chunk from standing pressed before the "
        "first stroke. Press: the Joint2/3 press at the end of the next chunk from hovering just "
        "before the pad lands. In both, nothing in the state tells the level: only the command "
        "can. Cruise: the predicted displacement under the fast command over that under the slow "
        "one, from the same mid-stroke states (1: the policy keeps whatever pace it has). "
        "Mid-stroke, as a fraction of the demonstrations (1: the command moves the chunk as much "
        "as the demonstrations differ; 0: the follower's own state decides): the cruise ratio "
        "(fast over slow) and the press difference (strong minus weak, Joint2/3 torque at the "
        "chunk's end).\n"
    )


AXIS_WORDS = {"physical": ("force", "speed"), "temporal": ("speed", "force")}


def _worst_cell(summary: dict, key: str) -> str:
    """Mean ± std over seeds and the largest, of a response figure in R; ∞ when some seed has a
    point that no rollout reached (fewer than three strokes), which no number can stand for."""
    values = summary[key]["per_seed"]
    if not np.isfinite(values).all():
        missing = int((~np.isfinite(values)).sum())
        return f"∞ ({missing} seed{'s' * (missing > 1)} with a point not reached)"
    return f"{_cell(summary[key], 2)} (max {max(values):.2f})"


def response_markdown(rows: Sequence[dict]) -> str:
    """The directive-response tables: per configuration the worst point and the other axis's
    influence per axis (units of R); then Bi-MoDe's curves, point by point."""
    rows = [r for r in rows if "response" in r]
    if not rows:
        return ""
    head = (
        "| Configuration | force: worst point | force: speed's influence | speed: worst point | "
        "speed: force's influence |\n|---|:-:|:-:|:-:|:-:|\n"
    )
    body = "".join(
        f"| {r['label']} | "
        + " | ".join(
            f"{_worst_cell(r['response'][axis], 'worst_error_R')} | "
            f"{_worst_cell(r['response'][axis], 'worst_other_axis_R')}"
            for axis in ("physical", "temporal")
        )
        + " |\n"
        for r in rows
    )
    out = (
        "## Directive response: every directive from 0 to 1 (units of R)\n\n"
        + head
        + body
        + "\nEach axis's directive at 0, 0.25, 0.5, 0.75 and 1, with the other directive at each "
        "of its trained levels (the evaluation's rollouts and the unseen-level study's together). "
        "Worst point: the largest |realised − reference line| of the 15 points; influence: the "
        "largest range of the feature over the other directive's levels at one directive. A "
        "directive that acts as a dial has both near 0; a switch has a large worst point between "
        "the levels.\n\n"
    )
    for r in rows:
        if r["configuration"] != "bimode":
            continue
        for axis in ("physical", "temporal"):
            a = r["response"][axis]
            own, other = AXIS_WORDS[axis]
            levels = a["levels"]
            out += (
                f"| {r['label']}: {axis} feature ({a['unit']}), mean over seeds (error in R) | "
                + " | ".join(f"{own} {v:g}" for v in levels)
                + " |\n|---|"
                + ":-:|" * len(levels)
                + "\n| reference line | "
                + " | ".join(f"{x:.3f}" for x in next(iter(a["curves"].values()))["reference"])
                + " |\n"
            )
            for o, c in a["curves"].items():
                out += (
                    f"| {other} {o} | "
                    + " | ".join(
                        "—" if not np.isfinite(m) else f"{m:.3f} ({e:+.2f})"
                        for m, e in zip(c["mean"], c["error_R"], strict=True)
                    )
                    + " |\n"
                )
            out += "\n"
    return out


def _cell(s: dict, digits: int = 3) -> str:
    if not np.isfinite(s["mean"]):
        return "—"
    text = f"{s['mean']:.{digits}f}"
    if len(s["per_seed"]) > 1:
        text += f" ± {s['std']:.{digits}f}"
    if s["n_missing"]:
        text += f" ({s['n_missing']} seed{'s' * (s['n_missing'] > 1)} without a line)"
    return text


def _tsr_cell(row: dict) -> str:
    s, n = row["successes"], row["rollouts"]
    if len(s["per_seed"]) == 1:
        return f"{int(s['mean'])}/{n}"
    return f"{s['mean']:.1f} ± {s['std']:.1f} / {n}"


def _mark(flag: bool) -> str:
    return "✓" if flag else "–"


def markdown(record: dict) -> str:
    """Table II (ours, then the paper's), the reference lines, and the interference table."""
    rows = record["rows"]
    seeds = max(len(r["train_seeds"]) for r in rows)
    head = (
        "| Configuration | Decoder cond. | z_u | TSR | Physical MDE ↓ | Physical slope → 1 | "
        "Temporal MDE ↓ | Temporal slope → 1 |\n|---|:-:|:-:|:-:|:-:|:-:|:-:|:-:|\n"
    )
    ours = head + "".join(
        f"| {r['label']} | {_mark(r['decoder_conditioned'])} | {_mark(r['z_u'])} | "
        f"{_tsr_cell(r)} | {_cell(r['physical']['mde'])} | {_cell(r['physical']['slope_ratio'])}"
        f" | {_cell(r['temporal']['mde'])} | {_cell(r['temporal']['slope_ratio'])} |\n"
        for r in rows
    )
    paper = head + "".join(
        f"| {DISPLAY_NAMES[n]} | {_mark(CONFIGURATIONS[n][0])} | "
        f"{_mark(CONFIGURATIONS[n][1])} | 45/45 | "
        f"{p['physical']['mde']:.3f} | {p['physical']['slope_ratio']:.3f} | "
        f"{p['temporal']['mde']:.3f} | {p['temporal']['slope_ratio']:.3f} |\n"
        for n, p in PAPER_TABLE_II.items()
    )
    ref = record["reference"]
    inter = (
        "| Configuration | physical feature when only speed changes | stroke duration when "
        "only force changes |\n|---|:-:|:-:|\n"
    ) + "".join(
        f"| {r['label']} | {_cell(r['interference']['physical_by_speed'], 2)} | "
        f"{_cell(r['interference']['temporal_by_force'], 2)} |\n"
        for r in rows
    )
    demo = record.get("demonstrations")
    if demo:
        inter += (
            f"| Demonstrations | {demo['physical_by_speed']['fraction']:.2f} | "
            f"{demo['temporal_by_force']['fraction']:.2f} |\n"
        )
    spread_note = f"mean ± std over {seeds} training seeds" if seeds > 1 else "one training seed"
    return (
        f"## Table II, simulated ({spread_note}; {rows[0]['rollouts']} rollouts per "
        "configuration and seed)\n\n"
        + ours
        + "\nTSR: rollouts that complete three full strokes with the cleaner on the board and no "
        "safety stop. MDE with the paper's common normaliser R.\n\n"
        "## Table II of the paper (real robot)\n\n"
        + paper
        + "\n## Reference lines (demonstrations)\n\n"
        f"- temporal: y = {ref['temporal']['a']:.3f} x + {ref['temporal']['b']:.3f} s, "
        f"R = {ref['temporal']['R']:.3f} s\n"
        f"- physical: y = {ref['physical']['a']:.3f} x + {ref['physical']['b']:.3f} Nm, "
        f"R = {ref['physical']['R']:.3f} Nm\n\n"
        "## Cross-axis interference (fraction of the demonstrated range; 0 = none)\n\n"
        + inter
        + ("\n" + response_markdown(rows) if any("response" in r for r in rows) else "")
        + ("\n" + teacher_forced_markdown(rows) if any("teacher_forced" in r for r in rows) else "")
    )


def unseen_markdown(unseen: Sequence[dict]) -> str:
    """The unseen-levels study over training seeds: realised feature at each unseen level against
    the reference line and the policy's own line (errors in units of R), and the MDE with them."""
    out = (
        "| axis | level | realised | reference line | error vs reference (R) | error vs "
        "own line (R) |\n|---|:-:|:-:|:-:|:-:|:-:|\n"
    )
    first = unseen[0]["axes"]
    for axis, a in first.items():
        for level in a["per_level"]:
            entries = [u["axes"][axis]["per_level"][level] for u in unseen]
            real = spread([e["mean"] for e in entries])
            own = spread([e.get("error_vs_trained_line_R", float("nan")) for e in entries])
            out += (
                f"| {axis} ({a['unit']}) | {level} | {_cell(real)} | "
                f"{entries[0]['reference']:.3f} | "
                f"{_cell(spread([e['error_vs_reference_R'] for e in entries]))} | "
                f"{_cell(own)} |\n"
            )
    out += (
        "\n| axis | MDE, trained levels only | MDE with the unseen levels | slope ratio with them |"
    )
    out += "\n|---|:-:|:-:|:-:|\n"
    for axis in first:
        with_u = [u["axes"][axis]["with_unseen"] for u in unseen]
        trained = [u.get("trained", {}).get(axis, {}).get("mde", float("nan")) for u in unseen]
        out += (
            f"| {axis} | {_cell(spread(trained))} | {_cell(spread([w['mde'] for w in with_u]))}"
            f" | {_cell(spread([w['slope_ratio'] for w in with_u]))} |\n"
        )
    return out


def teacher_forced_line(report: dict, preset: str) -> str:
    """One line of :func:`~bimode_edu.learning.fidelity.teacher_forced_report`: how chunks move and
    how strongly the commands decide them (not for the quick preset, whose policies are untrained;
    "—" for a ratio over a near-zero demonstration, as in the results' table)."""
    f = report["chunk_fidelity"]["by_speed"]
    line = (
        f"teacher-forced on the {report['on']} demonstrations: chunk displacement over recorded at "
        "0.5 s by speed level " + ", ".join(f"{v}: {g['ratio_0.5s']:.2f}" for v, g in f.items())
    )
    if preset == "quick":
        return line + " (the quick preset's command leverage means nothing: not shown)"
    lev = report["directive_leverage"]
    cruise = lev["temporal"]["cruise"]

    def ratios(axis: str, kind: str) -> str:
        values = {c: leverage_ratio(lev, axis, kind, c) for c in lev[axis][kind]["by_command"]}
        return ", ".join(
            f"{c}: {v:.2f}" if math.isfinite(v) else f"{c}: —" for c, v in values.items()
        )

    return (
        line
        + "; departure by speed command "
        + ratios("temporal", "departure")
        + "; press by force command "
        + ratios("physical", "press")
        + f"; cruise fast/slow {cruise['leverage']:.2f} (demonstrations "
        f"{cruise['demonstrated_leverage']:.2f})"
    )


def response_line(response: dict) -> str:
    """One line of :func:`~bimode_edu.evaluation.protocol.directive_response`: per axis the worst
    point and where, and the other directive's largest influence (units of R)."""
    return "; ".join(
        f"{name} directive: worst point {a['worst_error_R']:.3f} R at (directive, other) "
        f"{a['worst_at']}, influence of the other directive {a['worst_other_axis_R']:.3f} R"
        for name, a in (("force", response["physical"]), ("speed", response["temporal"]))
    )
