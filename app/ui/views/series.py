"""What the plots draw, as arrays: the thinned samples, the overlays (markers at times, levels,
each joint's bound from where its curve has entered it), case B (or a pinned run) resampled on A's
time, the phase portraits' pair of runs, and ranges fitted to the data on show.

uPlot draws every series over one shared x array, so a vertical marker at time m is
:data:`PER_MARKER` extra samples at x = m (the other series interpolated there) holding (y_min,
y_max, NaN) in the marker series and NaN elsewhere; NaN also separates the markers of several
joints in one series. Every series is thinned to at most :data:`MAX_POINTS` samples (≈ 8 bytes ×
points × series). The plots that draw them are :mod:`app.ui.views.plots`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ...core import Result, manifold_for
from ...core import thin as thin_indices

MAX_POINTS = 400
PER_MARKER = 3  # samples a vertical marker adds to x: its low end, its high end, and a NaN that cuts it from the next
LOG_FLOOR = 1e-10  # |e|, |σ| below this are drawn at it on the log scale


def thin(k: int, max_points: int = MAX_POINTS) -> np.ndarray:
    """Indices of at most ``max_points`` (default :data:`MAX_POINTS`) samples out of ``k``
    (:func:`app.core.sim.simulate.thin`)."""
    return thin_indices(k, max_points)


@dataclass
class Overlay:
    """What a plot draws besides the signals: marker times per joint, horizontal levels."""

    measured: list[float]  # measured t_σ or t_e per joint (∞ = none)
    predicted: list[float]  # predicted ones (∞ or NaN = none)
    band: float | None
    bound: list[float]  # predicted |e| bound per joint (∞ / NaN = none)
    limits: list[float] | None = None  # effort limits (τ plot, when saturating)
    events: dict[str, list[float]] = field(default_factory=dict)  # marker label -> its times (live mode)


def _on(t: np.ndarray, res: Result | None, name: str, j: int) -> np.ndarray:
    """Signal ``name`` of joint ``j`` of ``res`` at times ``t`` (NaN where B has no sample)."""
    if res is None or len(res.t) == 0:
        return np.full_like(t, np.nan)
    values = np.interp(t, res.t, getattr(res, name)[:, j])
    return np.where(t <= res.t[-1], values, np.nan)


def with_overlay(t: np.ndarray, curves: list[np.ndarray], labels: list[str], overlay: Overlay | None,
                 logged: bool, per_joint: int = 1) -> tuple[np.ndarray, ...]:
    """The data tuple of a plot: x, the curves (``per_joint`` per joint, joint by joint: A's and
    B's in compare mode), then one array per overlay series of ``labels`` (markers as duplicated
    x samples holding (y_min, y_max), levels as constant series)."""
    finite = np.concatenate([c[np.isfinite(c)] for c in curves]) if curves else np.zeros(0)
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    times: list[tuple[str, float]] = []
    if overlay is not None:
        for label in labels:
            if label.endswith("measured"):
                times += [(label, m) for m in overlay.measured if math.isfinite(m) and t[0] <= m <= t[-1]]
            elif label.endswith("predicted"):
                times += [(label, m) for m in overlay.predicted if math.isfinite(m) and t[0] <= m <= t[-1]]
            elif label in overlay.events:
                times += [(label, m) for m in overlay.events[label] if math.isfinite(m) and t[0] <= m <= t[-1]]
    x, ys, marks = _merge_markers(t, curves, labels, times, lo, hi)
    out = [x, *ys]
    for label in labels:
        if label.endswith("measured") or label.endswith("predicted") or (overlay is not None and label in overlay.events):
            out.append(marks[label])
        elif label.startswith("band"):
            level = overlay.band if overlay is not None and overlay.band else np.nan
            out.append(np.full(len(x), math.log10(level) if logged else (-level if label.endswith("−") else level)))
        elif label.startswith("bound"):
            out.append(_bound_line(label, x, ys[::per_joint], overlay, logged))
        elif label.startswith("limit"):
            lim = max(overlay.limits) if overlay is not None and overlay.limits else np.nan
            out.append(np.full(len(x), -lim if label.endswith("−") else lim))
    return tuple(np.asarray(a, dtype=float) for a in out)


def _bound_line(label: str, x: np.ndarray, ys: list[np.ndarray], overlay: Overlay | None, logged: bool) -> np.ndarray:
    """The predicted bound of joint j (``label`` "bound j", "bound j +" or "bound j −") as a level
    drawn from where the run's curve of joint j enters it for good (NaN before, and everywhere if
    it never does or there is no finite bound): a bound is what the error settles into, not a
    line across a transient or a run that never gets there. ``ys``: each joint's curve (A's)."""
    j = int(label.split()[1]) - 1
    bound = overlay.bound[j] if overlay is not None and j < len(overlay.bound) else math.nan
    line = np.full(len(x), np.nan)
    if not (math.isfinite(bound) and bound > 0.0) or j >= len(ys):
        return line
    curve = ys[j]
    level = math.log10(max(bound, LOG_FLOOR)) if logged else bound
    outside = np.flatnonzero(~((curve <= level) if logged else (np.abs(curve) <= level)))
    start = outside[-1] + 1 if outside.size else 0
    if start < len(x):
        line[start:] = level if logged or not label.endswith("−") else -level
    return line


def _merge_markers(t: np.ndarray, curves: list[np.ndarray], labels: list[str], times: list[tuple[str, float]],
                   lo: float, hi: float) -> tuple[np.ndarray, list[np.ndarray], dict[str, np.ndarray]]:
    """x and the curves with :data:`PER_MARKER` samples per marker of ``times`` (label, time) merged
    in, in time order (a marker after the samples at its time, ties in their order), and per label
    its marker series: (lo, hi, NaN) at its markers' samples, NaN elsewhere: a lone vertical segment
    each, cut from the next by its own NaN (two samples each joined markers close together into a
    zigzag: issue 31). One pass for all markers (a drag while live marks hundreds): each array is
    written once. A marker's curve samples lie on the curve, interpolated between its neighbours."""
    k = PER_MARKER
    order = sorted(range(len(times)), key=lambda i: times[i][1])
    m = np.array([times[i][1] for i in order], dtype=float)
    n, count = len(t), len(m)
    after = np.searchsorted(t, m, side="right")  # original samples at or before each marker
    at = after + k * np.arange(count)  # each marker's first sample in the merged arrays
    keep = np.arange(n) + k * np.searchsorted(m, t, side="left")  # the original samples' places
    x = np.empty(n + k * count)
    x[keep] = t
    for i in range(k):
        x[at + i] = m
    inside = after < n  # a marker at the last sample takes its value
    left, right = np.maximum(after - 1, 0), np.minimum(after, n - 1)
    span = t[right] - t[left]
    frac = np.where(inside & (span > 0), (m - t[left]) / np.where(span > 0, span, 1.0), 0.0)
    ys = []
    for c in curves:
        y = np.empty(n + k * count)
        value = np.where(inside, c[left] + (c[right] - c[left]) * frac, c[-1])
        y[keep] = c
        for i in range(k):
            y[at + i] = value
        ys.append(y)
    marks = {label: np.full(n + k * count, np.nan) for label in labels}
    for j, i in enumerate(order):
        marks[times[i][0]][at[j]], marks[times[i][0]][at[j] + 1] = lo, hi  # (the third stays NaN: the cut)
    return x, ys, marks


def phase_pair(a: Result, b: Result | None, j: int, idx: np.ndarray) -> tuple[np.ndarray, ...]:
    """Phase-portrait data of joint ``j`` for A and B on one x array: x = (e_A, e_B), series A =
    (ė_A, NaN…), B = (NaN…, ė_B) and each surface σ = 0 over x, NaN at the junction (no chord).
    B (thinned to ≤ MAX_POINTS samples) may be None: then only A is shown."""
    e_a, ed_a = a.e[idx, j], a.ed[idx, j]
    if b is not None and len(b.t) >= 2:
        k = thin(len(b.t))
        e_b, ed_b = b.e[k, j], b.ed[k, j]
    else:
        e_b = ed_b = np.zeros(0)
    x = np.concatenate([e_a, e_b])
    gap_a, gap_b = np.full(len(e_a), np.nan), np.full(len(e_b), np.nan)
    surf_a = manifold_for(a.scenario, j, x)
    surf_b = manifold_for(b.scenario, j, x) if len(e_b) else np.full(len(x), np.nan)
    if len(e_b):
        surf_a[len(e_a)] = surf_b[len(e_a)] = np.nan
    return x, np.concatenate([ed_a, gap_b]), np.concatenate([gap_a, ed_b]), surf_a, surf_b


def y_range(series: tuple[np.ndarray, ...], pad: float = 0.05) -> tuple[float, float]:
    """(low, high) over the finite values of ``series``, padded by ``pad`` of the span: uPlot's
    automatic range fails on NaN, which the markers and the compare-mode phase portraits use as
    gaps."""
    values = np.concatenate([v[np.isfinite(v)] for v in series])
    if values.size == 0:
        return -1.0, 1.0
    lo, hi = float(values.min()), float(values.max())
    span = hi - lo if hi > lo else max(abs(hi), 1.0)
    return _nice(lo - pad * span, hi + pad * span)


def _nice(lo: float, hi: float) -> tuple[float, float]:
    """(lo, hi) widened to multiples of a step a fiftieth of the span or less (a round power of
    10): a new run's range changes only when its curves need it, and the page keeps its chart (a
    new scale makes the page build the chart anew, at every streamed update before)."""
    step = 10.0 ** math.floor(math.log10((hi - lo) / 50.0)) if hi > lo else 1.0
    return math.floor(lo / step) * step, math.ceil(hi / step) * step
