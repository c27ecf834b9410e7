"""The metrics table (Markdown) of one session: ours, the paper's printed values, theory."""
from __future__ import annotations

import dataclasses
import math

from ..core import Result, paper_scenario, robot_spec
from ..core.compare import better
from ..core.scenario import noise_level

COLUMNS = (("iae", "IAE (rad·s)"), ("tv", "TV (N·m)"), ("l2", "2-norm"), ("t_sigma", "t_σ (s)"), ("t_e", "t_e (s)"), ("max_tau", "peak τ (N·m)"))


def fmt(x: float | None) -> str:
    if x is None:
        return "–"
    if not math.isfinite(x):
        return "∞ (never)"
    return f"{x:.4g}"


def is_paper_case(res: Result) -> bool:
    """True when the run is the paper's preset (either β convention) of a paper robot."""
    sc = res.scenario
    return robot_spec(sc.robot).from_paper and dataclasses.replace(sc, surface="printed") == paper_scenario(sc.robot)


def status_line(res: Result) -> str:
    if res.status == "ok":
        return f"ok: {res.t_end:.2f} s simulated in {res.elapsed:.2f} s"
    return f"{res.status}: {res.message}"


def metrics_markdown(res: Result, convergence: list[dict[str, bool]] | None = None, checking: bool = False) -> str:
    """The table; ``convergence`` (from the dt/2 re-run) marks metrics that are not converged."""
    sc = res.scenario
    mark = lambda j, k: "" if convergence is None or convergence[j].get(k, True) else " ⚠"  # noqa: E731
    lines = [f"**{robot_spec(sc.robot).title}**, {sc.controller}, β convention {sc.surface}, "
             f"control {sc.control if sc.control == 'continuous' else f'{sc.control:g} Hz'}, u = {sc.uncertainty:g}, "
             f"noise × {noise_level(sc):g}", ""]
    lines.append("| joint | " + " | ".join(h for _, h in COLUMNS) + " |")
    lines.append("|---" * (len(COLUMNS) + 1) + "|")
    paper = robot_spec(sc.robot).paper_table if is_paper_case(res) else None
    for j, m in enumerate(res.metrics):
        lines.append(f"| {j + 1} | " + " | ".join(fmt(m[k]) + mark(j, k) for k, _ in COLUMNS) + " |")
        if paper is not None:
            lines.append(f"| {j + 1} paper | " + " | ".join(fmt(paper[k][j]) if k in paper else "–" for k, _ in COLUMNS) + " |")
    if paper is not None:
        lines += ["", f"Paper rows: {paper['name']} (metrics undefined there; see README)."]
    if res.theory:
        lines += ["", "| joint | t_reach law (s) | t_slide (s) | predicted t_e (s) |", "|---|---|---|---|"]
        for j, th in enumerate(res.theory):
            lines.append(f"| {j + 1} | {fmt(th['t_reach_law'])} | {fmt(th.get('t_slide'))} | {fmt(th.get('t_e_pred'))} |")
    lines += ["", dt_line(res, convergence, checking)]
    lines += ["", f"Band for t_σ, t_e: {sc.band:g}. TV and 2-norm of the commanded torque."]
    return "\n".join(lines)


def dt_line(res: Result, convergence: list[dict[str, bool]] | None, checking: bool) -> str:
    """One line on the dt/2 check: running, all converged, or which metrics are not."""
    if convergence is None:
        return "dt check: re-running at dt/2…" if checking else "dt check: not run (the run did not finish)"
    names = dict(COLUMNS)
    bad = [f"{names[k]} joint {j + 1}" for j, row in enumerate(convergence) for k, ok in row.items() if not ok]
    if not bad:
        return f"dt check: every metric within 2 % at dt/2 = {res.scenario.dt / 2:g} s ✓"
    return "**not dt-converged** (⚠, > 2 % change at dt/2): " + ", ".join(bad)


def compare_markdown(a: Result, b: Result | None) -> str:
    """Metrics of A and B side by side: each cell "A / B", the better one in bold (lower wins)."""
    sa = a.scenario
    lines = [f"**Compare** on {robot_spec(sa.robot).title}, u = {sa.uncertainty:g}, noise × {noise_level(sa):g}"]
    lines.append(f"- **A**: {describe(sa)}")
    if b is None:
        return "\n".join(lines + ["- **B**: running…"])
    lines += [f"- **B**: {describe(b.scenario)}", "", "Each cell: A / B, the better (lower) in **bold**.", ""]
    lines.append("| joint | " + " | ".join(h for _, h in COLUMNS) + " |")
    lines.append("|---" * (len(COLUMNS) + 1) + "|")
    wins = {"A": 0, "B": 0}
    for j, (ma, mb) in enumerate(zip(a.metrics, b.metrics)):
        cells = []
        for k, _ in COLUMNS:
            win = better(ma[k], mb[k])
            wins[win] = wins.get(win, 0) + 1
            fa, fb = fmt(ma[k]), fmt(mb[k])
            cells.append(f"**{fa}** / {fb}" if win == "A" else f"{fa} / **{fb}**" if win == "B" else f"{fa} / {fb}")
        lines.append(f"| {j + 1} | " + " | ".join(cells) + " |")
    lines += ["", f"Better values: A {wins['A']}, B {wins['B']}. Status A: {status_line(a)}; B: {status_line(b)}."]
    return "\n".join(lines)


def describe(sc) -> str:
    """The controller side of a scenario in a few words."""
    control = "continuous" if sc.control == "continuous" else f"{sc.control:g} Hz"
    gains = {
        "tsm": f"β = {list(sc.beta)}, k1 = {list(sc.k1)}, k2 = {list(sc.k2)}, γ = {sc.gamma:.3g}, ρ = {sc.rho:.3g}",
        "tsm_discontinuous": f"β = {list(sc.beta)}, k1 = {list(sc.k1)}, k2 = {list(sc.k2)}, {sc.switching}, Δ = {sc.boundary:g}",
        "smc": f"λ = {list(sc.lam)}, k1 = {list(sc.k1)}, k2 = {list(sc.k2)}, {sc.switching}, Δ = {sc.boundary:g}",
        "ctc": f"kp = {list(sc.kp)}, kd = {list(sc.kd)}",
    }[sc.controller]
    surface = f", {sc.surface} β" if sc.controller.startswith("tsm") else ""
    return f"{sc.controller}{surface}, {control}: {gains}"
