"""Band-limited white noise on the applied torque (paper §4.1 and §4.2, Simulink semantics).

Simulink's *Band-Limited White Noise* block with noise power P and sample time Ts outputs a
zero-order-held Gaussian sequence of variance P/Ts, a new independent sample every Ts seconds.
One independent sequence per joint, from ``numpy.random.default_rng(seed)``; P = 0 is off.
"""
from __future__ import annotations

import math

import numpy as np


def band_limited_noise(power: float, sample_time: float, duration: float, dof: int, seed: int) -> np.ndarray:
    """Samples w[k], shape (K, dof), N·m; the noise on [k·Ts, (k+1)·Ts) is w[k].

    K covers ``duration`` plus one spare sample. Variance P/Ts (P in N²·m²·s).
    """
    count = int(math.floor(duration / sample_time + 1e-9)) + 2
    if power == 0.0:
        return np.zeros((count, dof))
    rng = np.random.default_rng(seed)
    return rng.normal(0.0, math.sqrt(power / sample_time), size=(count, dof))


def noise_index(t: float, sample_time: float) -> int:
    """Index k of the noise sample held at time t: floor(t / Ts) (robust to round-off)."""
    return int(math.floor(t / sample_time + 1e-9))
