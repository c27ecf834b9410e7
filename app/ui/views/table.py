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

from ...core import (EffortMatch, Result, Scenario, beta_reading, better, comparable, controller_label, describe, lessons,
                    noise_level, paper_scenario, robot_spec)

ROW = (("iae", "IAE", "rad·s"), ("t_e", "t_e", "s"), ("tv", "TV", "N·m"))
# the row's effort column, by the effort compared (app.core's EFFORTS; None: no matching): the key, its
# header, its tooltip. The default is the transient peak: the peak of |τ| at t = 0 is the initial error
# step in every case, the same for any gains that share k1·σ(0) (issue 32)
EFFORT_COLUMN = {
    None: ("peak_transient", "peak |τ|", "N·m, after the initial error step (from the moment |e| has fallen 10 %); "
                                         "the step at t = 0 is in the full table"),
    "peak": ("peak_transient", "peak |τ|", "N·m, after the initial error step: the effort B was matched on"),
    "peak_all": ("max_tau", "peak |τ|₀", "N·m, the t = 0 step included: the effort B was matched on"),
    "rms": ("rms_feedback", "RMS τ−τ_ff", "N·m, the RMS of the feedback part (τ less the nominal torque along "
                                          "the reference): the effort B was matched on"),
    "rms_all": ("rms_tau", "RMS τ", "N·m, gravity included: the effort B was matched on"),
}
FULL = (("iae", "IAE (rad·s)"), ("tv", "TV (N·m)"), ("l2", "2-norm (N·m·s^½)"), ("t_sigma", "t_σ (s)"),
        ("t_e", "t_e (s)"), ("peak_transient", "peak \\|τ\\| after the initial step (N·m)"),
        ("max_tau", "peak \\|τ\\| incl. the t = 0 step (N·m)"), ("rms_feedback", "RMS of τ − τ_ff (N·m)"),
        ("at_limit", "at τ limit"), ("v_ratio", "peak \\|q̇\\| / limit"))
# (pipes inside a Markdown table cell are escaped)
COMPARED = ("iae", "tv", "l2", "t_sigma", "t_e", "peak_transient", "max_tau", "rms_feedback")  # the compare table's rows


def fmt(x: float | None, digits: int = 4) -> str:
    if x is None:
        return "–"
    if isinstance(x, float) and math.isnan(x):
        return "–"
    if not math.isfinite(x):
        return "∞"
    return f"{x:.{digits}g}"


def value_of(metrics: dict, key: str, duration: float) -> float:
    """Metric ``key`` of one joint's ``metrics``; ``rms_tau`` (N·m) is the RMS of τ over the run,
    its 2-norm over √T (``duration`` T, s)."""
    if key == "rms_tau":
        return metrics["l2"] / math.sqrt(duration) if duration > 0 else math.nan
    return metrics[key]


def shown(res: Result, j: int, key: str, accurate: list[dict] | None, flags: list[dict] | None) -> tuple[float, bool]:
    """(the value to show for metric ``key`` of joint ``j``, whether it is the accurate one
    replacing a fixed-step artefact)."""
    base = "l2" if key == "rms_tau" else key
    if accurate is not None and flags is not None and not flags[j].get(base, True):
        return value_of(accurate[j], key, res.t_end), True
    return value_of(res.metrics[j], key, res.t_end), False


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
                    previous_flags: list[dict] | None = None, effort: str | None = None,
                    b_accurate: list[dict] | None = None, b_flags: list[dict] | None = None) -> str:
    """The compact metric row: per joint IAE, t_e, TV and an effort (:data:`EFFORT_COLUMN`: the
    transient peak, or in compare mode the ``effort`` B was matched on), A / B in compare mode
    (B's ≈ values from its own check, ``b_accurate`` and ``b_flags``), with the change since the
    previous run of the same case (``previous``, with its check's ``previous_accurate`` and
    ``previous_flags`` if it came: see :func:`baseline`), the accurate value where the fixed step
    was off, and the cells a lesson points at highlighted."""
    sc = res.scenario
    row = ROW + (EFFORT_COLUMN[effort],)
    head = "".join(f'<th title="{html.escape(unit)}">{name}</th>' for _, name, unit in row)
    rows = []
    approximated = False  # some cell shows the accurate value
    if not comparable(res.status):
        rows.append(f'<tr><td colspan="{len(row) + 1}" class="bad">{html.escape(status_line(res))}: no metrics to compare</td></tr>')
    else:
        same = previous is not None and previous.scenario.dof == sc.dof and comparable(previous.status)
        for j in range(sc.dof):
            cells = []
            for key, _, _ in row:
                value, replaced = shown(res, j, key, accurate, flags)
                text = fmt(value)
                tip = ""
                if replaced:
                    approximated = True
                    text = "≈" + text
                    tip = f' title="continuous-time value; the fixed-step RK4 gave {fmt(value_of(res.metrics[j], key, res.t_end))} (an integrator artefact)"'
                elif key in ("tv", "l2") and checking:
                    tip = ' title="the accuracy check is running"'
                if b is not None and comparable(b.status):
                    bv, b_replaced = shown(b, j, key, b_accurate, b_flags)
                    approximated = approximated or b_replaced
                    win = better(value, bv, a_ok=True, b_ok=True)
                    text = ("≈" if replaced else "") + fmt(value, 3)  # three digits: two numbers share a cell
                    tb = ("≈" if b_replaced else "") + fmt(bv, 3)
                    fa, fb = (f"<b>{text}</b>", tb) if win == "A" else ((text, f"<b>{tb}</b>") if win == "B" else (text, tb))
                    text = f'{fa}<span class="vs">{fb}</span>'  # B under A (side by side cut the row at 1280 px)
                elif b is not None:
                    text = f'<b>{text}</b><span class="vs">✕</span>'
                elif same:
                    text += _delta(value, *baseline(previous, j, key, flags is not None, replaced,  # type: ignore[arg-type]
                                                    previous_accurate, previous_flags))
                cls = ' class="hl"' if f"metric:{key}" in highlight or (key == "peak_transient" and "metric:max_tau" in highlight) else ""
                cells.append(f"<td{cls}{tip}>{text}</td>")
            rows.append(f"<tr><td>joint {j + 1}</td>{''.join(cells)}</tr>")
    note = "A above B, the better in bold" if b is not None else "▼▲ vs the previous run of this case"
    if b is None and b_pending:  # compare mode, B still running: A alone would read as the answer
        note = "<b>B: computing…</b> (A shown)"
    if b is not None and not comparable(b.status):
        note = f"B {html.escape(status_line(b))}: never the better"
    if approximated:
        note += " · ≈: the continuous-time value (the fixed step was > 2 % off)"
    tip = f"t_e: the first time after which |e| ≤ {sc.band:g} rad for good, held at least 0.5 s (∞: never within the run)"
    return (f'<div class="tsmc-metrics"><table><tr><th>joint</th>{head}</tr>{"".join(rows)}</table>'
            f'<div class="tsmc-note" title="{tip}">{note} · t_e: |e| ≤ {sc.band:g} rad for good (∞: never)</div></div>')


def situation(sc: Scenario) -> str:
    """A scenario's situation in a few words: "u = 1, noise × 1, control 200 Hz" (", the exact
    model" when the plant is the controller's own model: then there is no u)."""
    control = "" if sc.control == "continuous" else f", control {sc.control:g} Hz"
    if sc.plant == "nominal":
        return f"the exact model (no uncertainty), noise × {noise_level(sc):g}{control}"
    return f"uncertainty u = {sc.uncertainty:g}, noise × {noise_level(sc):g}{control}"


# a scenario field as the case line names a change of it
FIELD_NAMES = {"beta": "β", "gamma": "γ", "rho": "ρ", "lam": "λ", "sta_alpha": "STA α", "sta_beta": "STA β",
               "noise_power": "noise", "noise_sample_time": "noise Ts", "uncertainty": "uncertainty u", "plant": "plant",
               "boundary": "Δ", "velocity": "q̇ filter", "velocity_cutoff": "filter cut-off", "q_noise": "q noise",
               "saturate": "torque limits", "surface": "β reading"}


def case_line(sc: Scenario, case: str, lesson: int | None = None) -> str:
    """One line (HTML) on the case on show and where it came from: ``case`` "opening", "paper",
    "link", "teacher", "lesson" (``lesson``: its index), "before lesson" (free tuning again) or ""
    (a preset, a map cell, tuned gains); the longer
    reason in a tooltip."""
    spec = robot_spec(sc.robot)
    if case == "opening" and "opening" in spec.raw:
        short, why = spec.raw["opening"]["short"], spec.raw["opening"]["why"]
        return f'<b>Opening case</b>: {short} <u title="{html.escape(why)}">why?</u>'
    if case == "paper" and "paper_why" in spec.raw:
        return f'<b>{spec.raw["paper_short"]}</b> <u title="{html.escape(spec.raw["paper_why"])}">why?</u>'
    if case == "opening":
        return "<b>This arm's preset</b>: every joint settles in about 0.2 s at u = 1 (payload + 10 % inertia)."
    if case == "link":
        return "<b>Opened from a link</b>: " + html.escape(describe(sc)) + f"; {situation(sc)}"
    if case == "teacher":
        return "<b>Sent by the teacher</b>: " + html.escape(describe(sc)) + f"; {situation(sc)}"
    if case == "before lesson":
        return "<b>Back to free tuning</b>, with the case you had before the lessons: " + html.escape(describe(sc)) + f"; {situation(sc)}"
    if case == "lesson" and lesson is not None:
        item = lessons()[lesson]
        b = f", B: {html.escape(controller_label(item.b))}" if item.b is not None else ""
        return f"<b>Lesson {lesson + 1}: {html.escape(item.short)}</b> — A: {html.escape(controller_label(sc))}{b}; {situation(sc)}"
    return "<b>Loaded</b>: " + html.escape(describe(sc)) + f"; {situation(sc)}"


def changes_line(fields: set[str]) -> str:
    """What the case line adds after an edit: the fields changed since the case was applied."""
    names = sorted({FIELD_NAMES.get(f, f) for f in fields})
    return f' · <b>your changes</b>: {html.escape(", ".join(names))}' if names else ""


def differences(first: Scenario, other: Scenario, most: int = 4) -> str:
    """What ``other`` changes of ``first``, in a few words ("β 15 → 20, k2 30 → 60"; "the same
    case" if nothing): a pinned run's legend line."""
    said = []
    for f in dataclasses.fields(first):
        a, b = getattr(first, f.name), getattr(other, f.name)
        if a != b:
            said.append(f"{FIELD_NAMES.get(f.name, f.name)} {_short(a)} → {_short(b)}")
    if not said:
        return "the same case"
    return ", ".join(said[:most]) + (f" and {len(said) - most} more" if len(said) > most else "")


def values_of(sc: Scenario, others: list[Scenario], most: int = 4) -> str:
    """``sc``'s values of what the ``others`` change of it ("β 15, k2 30"; "" if they change
    nothing): the first pinned run's legend line, so that "β 15 → 20" below it reads from it."""
    names = [f.name for f in dataclasses.fields(sc) if any(getattr(o, f.name) != getattr(sc, f.name) for o in others)]
    said = ", ".join(f"{FIELD_NAMES.get(n, n)} {_short(getattr(sc, n))}" for n in names[:most])
    return said + (f" and {len(names) - most} more" if len(names) > most else "")


def _short(value: object) -> str:
    if isinstance(value, tuple):
        values = {_short(v) for v in value}
        return values.pop() if len(values) == 1 else "(" + ", ".join(_short(v) for v in value) + ")"
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value)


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


def compare_table(a: Result, b: Result | None, match: EffortMatch | None = None, a_accurate: list[dict] | None = None,
                  a_flags: list[dict] | None = None, b_accurate: list[dict] | None = None, b_flags: list[dict] | None = None) -> str:
    """Metrics of A and B (Markdown), a row per metric and a column per joint (narrow enough for a
    column: a row per joint with six metrics ran the numbers together at 1920 px, issue 31): each
    cell "A / B", the better one in bold, ≈ where a fixed-step value was an artefact (each run's own
    check); with ``match`` (B scaled to A's effort) the effort targeted and the effort B reached."""
    sa = a.scenario
    lines = [f"**Compare** on {robot_spec(sa.robot).title}, u = {sa.uncertainty:g}, noise × {noise_level(sa):g}",
             f"- **A**: {describe(sa)}"]
    if b is None:
        return "\n".join(lines + ["- **B**: running…"])
    lines += [f"- **B**: {describe(b.scenario)}"] + ([f"- **Effort**: {match.line()}"] if match is not None else [])
    lines += ["", "Each cell: A / B, the better (lower) in **bold**; a run that did not finish is never the better; "
              "≈: the continuous-time value where the fixed step was > 2 % off.", ""]
    n = len(a.metrics)
    lines.append("| metric | " + " | ".join(f"joint {j + 1}" for j in range(n)) + " |")
    lines.append("|---" * (n + 1) + "|")
    wins = {"A": 0, "B": 0, "": 0}
    a_ok, b_ok = comparable(a.status), comparable(b.status)
    names = dict(FULL)
    for k in COMPARED:
        cells = []
        for j in range(n):
            va, ra = shown(a, j, k, a_accurate, a_flags)
            vb, rb = shown(b, j, k, b_accurate, b_flags)
            win = better(va, vb, a_ok=a_ok, b_ok=b_ok)
            wins[win] += 1
            fa = ("≈" if ra else "") + fmt(va) if a_ok else "✕"
            fb = ("≈" if rb else "") + fmt(vb) if b_ok else "✕"
            cells.append(f"**{fa}** / {fb}" if win == "A" else f"{fa} / **{fb}**" if win == "B" else f"{fa} / {fb}")
        lines.append(f"| {names[k]} | " + " | ".join(cells) + " |")
    lines += ["", f"Better values: A {wins['A']}, B {wins['B']}. Status A: {status_line(a)}; B: {status_line(b)}."]
    return "\n".join(lines)
