"""The metrics table (Markdown) of one session: ours, the paper's printed values, theory."""
from __future__ import annotations

import dataclasses
import math

from ..core import Result, paper_scenario, robot_spec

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
             f"P = {sc.noise_power:g}", ""]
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
