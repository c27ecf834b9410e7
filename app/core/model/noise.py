"""Band-limited white noise on the applied torque (paper §4.1 and §4.2, Simulink semantics).

Simulink's *Band-Limited White Noise* block with noise power P and sample time Ts outputs a
zero-order-held Gaussian sequence of variance P/Ts, a new independent sample every Ts seconds.
One independent sequence per joint, from ``numpy.random.default_rng(seed)``; P = 0 is off.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np


def band_limited_noise(power: float | Sequence[float], sample_time: float, duration: float, dof: int, seed: int) -> np.ndarray:
    """Samples w[k], shape (K, dof), N·m; the noise on [k·Ts, (k+1)·Ts) is w[k].

    K covers ``duration`` plus one spare sample. Variance P/Ts per joint (P in N²·m²·s, one value
    for every joint or one per joint).
    """
    count = int(math.floor(duration / sample_time + 1e-9)) + 2
    scale = np.sqrt(np.broadcast_to(np.asarray(power, dtype=float), (dof,)) / sample_time)
    if not np.any(scale):
        return np.zeros((count, dof))
    rng = np.random.default_rng(seed)
    return rng.standard_normal(size=(count, dof)) * scale


def step_sample(k, steps_per_sample: float):
    """Index of the noise sample held at integration step ``k`` when a sample lasts
    ``steps_per_sample`` = Ts/dt steps: floor(k / (Ts/dt)), robust to round-off. ``k`` an int
    (gives an int) or an integer array (gives an int64 array). Both kernels of
    :mod:`app.core.sim.kernel` write the same expression inline (closed_loop.cpp in C++)."""
    if isinstance(k, np.ndarray):
        return (k / steps_per_sample + 1e-9).astype(np.int64)
    return int(k / steps_per_sample + 1e-9)


def noise_index(t: float, sample_time: float) -> int:
    """Index k of the noise sample held at time t: floor(t / Ts) (robust to round-off)."""
    return int(math.floor(t / sample_time + 1e-9))


def measurement_noise(std: float, samples: int, dof: int, seed: int) -> np.ndarray:
    """Joint-angle measurement noise, shape (samples, dof), rad: one independent Gaussian row of
    standard deviation ``std`` per controller sample, from a stream of ``seed`` independent of
    the torque noise's (``default_rng([seed, 1])``); ``std`` = 0 is off."""
    if std == 0.0:
        return np.zeros((samples, dof))
    return np.random.default_rng([seed, 1]).normal(0.0, std, size=(samples, dof))
