"""The numbers of a run as the panel shows them: the compact metric row (HTML), the full table
(Markdown: every metric, the accurate values, the predictions, the paper's printed numbers), the
compare table and the status line. Formatting only: every number comes from :mod:`app.core`.

Honesty rules (issue "fidelity"): a value the accuracy check found to be an integrator artefact
(> 2 % from the accurate solution) is shown as the accurate value, marked "≈", with the
fixed-step value in its tooltip; a diverged run shows "diverged at t" instead of metrics and is
never the better one in compare mode.
"""
from __future__ import annotations

import dataclasses
import html
import math

from ..core import (EffortMatch, Result, beta_reading, better, comparable, controller_label, describe, noise_level, paper_scenario,
                    robot_spec)

ROW = (("iae", "IAE", "rad·s"), ("t_e", "t_e", "s"), ("tv", "TV", "N·m"), ("max_tau", "peak |τ|", "N·m"))
FULL = (("iae", "IAE (rad·s)"), ("tv", "TV (N·m)"), ("l2", "2-norm (N·m·s^½)"), ("t_sigma", "t_σ (s)"),
        ("t_e", "t_e (s)"), ("max_tau", "peak \\|τ\\| (N·m)"), ("at_limit", "at τ limit"), ("v_ratio", "peak \\|q̇\\| / limit"))
# (pipes inside a Markdown table cell are escaped)


def fmt(x: float | None, digits: int = 4) -> str:
    if x is None:
        return "–"
    if isinstance(x, float) and math.isnan(x):
        return "–"
    if not math.isfinite(x):
        return "∞"
    return f"{x:.{digits}g}"


def shown(res: Result, j: int, key: str, accurate: list[dict] | None, flags: list[dict] | None) -> tuple[float, bool]:
    """(the value to show for metric ``key`` of joint ``j``, whether it is the accurate one
    replacing a fixed-step artefact)."""
    value = res.metrics[j][key]
    if accurate is not None and flags is not None and not flags[j].get(key, True):
        return accurate[j][key], True
    return value, False


def _delta(now: float, before: float | None, what: str = "") -> str:
    if before is None or not (math.isfinite(now) and math.isfinite(before)) or before == 0:
        return ""
    change = (now - before) / abs(before)
    if abs(change) < 0.005:
        return ""
    arrow, cls = ("▼", "delta-good") if change < 0 else ("▲", "delta-bad")
    return f' <span class="{cls}" title="change since the previous run{what}">{arrow}{abs(change) * 100:.0f}%</span>'


def baseline(previous: Result, j: int, key: str, checked: bool, replaced: bool, accurate: list[dict] | None,
             flags: list[dict] | None) -> tuple[float | None, str]:
    """What a cell's ▼▲ compares with, like with like, and its words for the tooltip: once the
    run on show is checked, the previous run's value as it was on show (``accurate``, ``flags``:
    its check; its ≈ value where that was an artefact); before, or when the previous run was
    never checked, its fixed-step value — and nothing for a ≈ cell with no ≈ to compare with."""
    if checked and flags is not None:
        return shown(previous, j, key, accurate, flags)[0], " (the values on show: ≈ where the fixed step was off)"
    if replaced:
        return None, ""
    return previous.metrics[j][key], " (fixed-step values)"


def metric_row_html(res: Result, previous: Result | None = None, accurate: list[dict] | None = None,
                    flags: list[dict] | None = None, checking: bool = False, highlight: tuple[str, ...] = (),
                    b: Result | None = None, b_pending: bool = False, previous_accurate: list[dict] | None = None,
                    previous_flags: list[dict] | None = None) -> str:
    """The compact metric row: per joint IAE, t_e, TV, peak |τ| (A / B in compare mode), with the
    change since the previous run (``previous``, with its check's ``previous_accurate`` and
    ``previous_flags`` if it came: see :func:`baseline`), the accurate value where the fixed step
    was off, and the cells a lesson points at highlighted."""
    sc = res.scenario
    head = "".join(f'<th title="{unit}">{name}</th>' for _, name, unit in ROW)
    rows = []
    approximated = False  # some cell shows the accurate value
    if not comparable(res.status):
        rows.append(f'<tr><td colspan="{len(ROW) + 1}" class="bad">{html.escape(status_line(res))}: no metrics to compare</td></tr>')
    else:
        same = previous is not None and previous.scenario.dof == sc.dof and comparable(previous.status)
        for j in range(sc.dof):
            cells = []
            for key, _, _ in ROW:
                value, replaced = shown(res, j, key, accurate, flags)
                text = fmt(value)
                tip = ""
                if replaced:
                    approximated = True
                    text = "≈" + text
                    tip = f' title="continuous-time value; the fixed-step RK4 gave {fmt(res.metrics[j][key])} (an integrator artefact)"'
                elif key in ("tv", "l2") and checking:
                    tip = ' title="the accuracy check is running"'
                if b is not None and comparable(b.status):
                    bv = b.metrics[j][key]
                    win = better(value, bv, a_ok=True, b_ok=True)
                    text = ("≈" if replaced else "") + fmt(value, 3)  # three digits: two numbers share a cell
                    fa, fb = (f"<b>{text}</b>", fmt(bv, 3)) if win == "A" else ((text, f"<b>{fmt(bv, 3)}</b>") if win == "B" else (text, fmt(bv, 3)))
                    text = f'{fa}<span class="vs"> / {fb}</span>'  # (a projector puts B under A)
                elif b is not None:
                    text = f'<b>{text}</b><span class="vs"> / ✕</span>'
                elif same:
                    text += _delta(value, *baseline(previous, j, key, flags is not None, replaced,  # type: ignore[arg-type]
                                                    previous_accurate, previous_flags))
                cls = ' class="hl"' if f"metric:{key}" in highlight else ""
                cells.append(f"<td{cls}{tip}>{text}</td>")
            rows.append(f"<tr><td>joint {j + 1}</td>{''.join(cells)}</tr>")
    note = "A / B, the better in bold" if b is not None else "▼▲ vs the previous run"
    if b is None and b_pending:  # compare mode, B still running: A alone would read as the answer
        note = "<b>B: computing…</b> (A shown)"
    if b is not None and not comparable(b.status):
        note = f"B {html.escape(status_line(b))}: never the better"
    if approximated:
        note += " · ≈: the continuous-time value (the fixed step was > 2 % off)"
    tip = f"t_e: the first time after which |e| ≤ {sc.band:g} rad for good, held at least 0.5 s (∞: never within the run)"
    return (f'<div class="tsmc-metrics"><table><tr><th>joint</th>{head}</tr>{"".join(rows)}</table>'
            f'<div class="tsmc-note" title="{tip}">{note} · t_e: |e| ≤ {sc.band:g} rad for good (∞: never)</div></div>')


def is_paper_case(res: Result) -> bool:
    """True when the run is the paper's preset (either β convention) of a paper robot."""
    sc = res.scenario
    return robot_spec(sc.robot).from_paper and dataclasses.replace(sc, surface="printed") == paper_scenario(sc.robot)


def status_line(res: Result) -> str:
    if res.status == "ok":
        return f"ok: {res.t_end:.2f} s simulated in {res.elapsed:.2f} s"
    return f"{res.status}: {res.message}"


def full_table(res: Result, accurate: list[dict] | None = None, flags: list[dict] | None = None,
               predictions: list[dict] | None = None, checking: bool = False, check_failed: str | None = None) -> str:
    """Every metric per joint (Markdown), the accurate values, the predictions and, for the
    paper's presets, the paper's printed numbers; ``check_failed``: why the accuracy check failed."""
    sc = res.scenario
    lines = [f"**{robot_spec(sc.robot).title}**, {controller_label(sc)}, {beta_reading(sc)}, "
             f"control {sc.control if sc.control == 'continuous' else f'{sc.control:g} Hz'}, u = {sc.uncertainty:g}, "
             f"noise × {noise_level(sc):g}" + (", plant = the controller's own model (exact)" if sc.plant == "nominal" else ""), ""]
    if not comparable(res.status):
        lines.append(f"**{status_line(res)}** — the metrics below cover the run up to there and compare with nothing.")
        lines.append("")
    paper = robot_spec(sc.robot).paper_table if is_paper_case(res) else None
    n = len(res.metrics)
    heads = [f"joint {j + 1}" for j in range(n)] + ([f"paper {j + 1}" for j in range(n)] if paper is not None else [])
    lines.append("| metric | " + " | ".join(heads) + " |")  # a row per metric: narrow enough for a column
    lines.append("|---" * (len(heads) + 1) + "|")
    for key, name in FULL:
        cells = []
        for j, m in enumerate(res.metrics):
            value = m[key]
            text = f"{100 * value:.1f} %" if key == "at_limit" else fmt(value)
            if key == "v_ratio" and value > 1.0:
                text = f"**{text} ⚠**"
            if accurate is not None and flags is not None and not flags[j].get(key, True):
                text = f"{text} ⚠ ≈ {fmt(accurate[j][key])}"
            cells.append(text)
        if paper is not None:
            cells += [f"{paper[key][j]:g}" if key in paper else "–" for j in range(n)]  # as printed
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", accuracy_line(res, flags, checking, check_failed)]
    if paper is not None:
        lines += ["", f"Paper columns: {paper['name']} (its metrics are undefined; see docs/paper-notes.md)."]
    if predictions:
        sampled = "" if sc.control == "continuous" else "; no bound for sampled control: the hold adds an error it does not cover"
        lines += ["", "**Predicted** (t_σ, t_e: exact nominal error dynamics; offset, bound: where the law balances "
                  f"the model error, with the worst noise{sampled}):", "",
                  "| predicted | " + " | ".join(f"joint {j + 1}" for j in range(len(predictions))) + " |",
                  "|---" * (len(predictions) + 1) + "|"]
        for key, name, digits in (("t_sigma", "t_σ (s)", 4), ("t_e", "t_e (s)", 4), ("t_slide", "sliding (s)", 4),
                                  ("offset", "steady offset (rad)", 3), ("bound", "bound (rad)", 3)):
            lines.append(f"| {name} | " + " | ".join(fmt(p[key], digits) for p in predictions) + " |")
    lines += ["", f"Band for t_σ, t_e: {sc.band:g}, held for at least 0.5 s. TV and 2-norm of the actuators' torque."]
    return "\n".join(lines)


def accuracy_line(res: Result, flags: list[dict] | None, checking: bool, failed: str | None = None) -> str:
    """One line on the accuracy check: running, failed (``failed``: why), all agree, or which
    metrics are artefacts."""
    if flags is None:
        if failed:
            return f"Accuracy check failed: {failed} (the run's own numbers stand, unchecked)"
        if checking:
            return "Accuracy check: solving the continuous-time closed loop…"
        return "Accuracy check: not run" + ("" if comparable(res.status) else " (the run did not finish)")
    names = dict(FULL)
    bad = [f"{names[k]} joint {j + 1}" for j, row in enumerate(flags) for k, ok in row.items() if not ok]
    if not bad:
        return "Accuracy check: every metric within 2 % of the continuous-time solution ✓"
    return ("**Integrator artefacts** (⚠, > 2 % from the continuous-time solution; the ≈ value is that solution's): "
            + ", ".join(bad))


def compare_table(a: Result, b: Result | None, match: EffortMatch | None = None) -> str:
    """Metrics of A and B side by side (Markdown): each cell "A / B", the better one in bold;
    with ``match`` (B scaled to A's effort) the effort targeted and the effort B reached."""
    sa = a.scenario
    lines = [f"**Compare** on {robot_spec(sa.robot).title}, u = {sa.uncertainty:g}, noise × {noise_level(sa):g}",
             f"- **A**: {describe(sa)}"]
    if b is None:
        return "\n".join(lines + ["- **B**: running…"])
    lines += [f"- **B**: {describe(b.scenario)}"] + ([f"- **Effort**: {match.line()}"] if match is not None else [])
    lines += ["", "Each cell: A / B, the better (lower) in **bold**; a run that did "
              "not finish is never the better.", ""]
    lines.append("| joint | " + " | ".join(h for _, h in FULL[:6]) + " |")
    lines.append("|---" * 7 + "|")
    wins = {"A": 0, "B": 0, "": 0}
    a_ok, b_ok = comparable(a.status), comparable(b.status)
    for j, (ma, mb) in enumerate(zip(a.metrics, b.metrics)):
        cells = []
        for k, _ in FULL[:6]:
            win = better(ma[k], mb[k], a_ok=a_ok, b_ok=b_ok)
            wins[win] += 1
            fa = fmt(ma[k]) if a_ok else "✕"
            fb = fmt(mb[k]) if b_ok else "✕"
            cells.append(f"**{fa}** / {fb}" if win == "A" else f"{fa} / **{fb}**" if win == "B" else f"{fa} / {fb}")
        lines.append(f"| {j + 1} | " + " | ".join(cells) + " |")
    lines += ["", f"Better values: A {wins['A']}, B {wins['B']}. Status A: {status_line(a)}; B: {status_line(b)}."]
    return "\n".join(lines)
