"""The rules a scenario field obeys: each raises ``ValueError`` whose message starts with the
field's name and states the allowed range (``gamma: must be in the open interval (1, 2), got 2.0``)."""
from __future__ import annotations

import math
from typing import Any

Vector = tuple[float, ...]


SHOWN = 60  # characters of a bad value a message repeats


def shown(value: Any) -> str:
    """``value`` for a message: an integer too long to print as "an integer of N digits", any
    other value's repr cut to :data:`SHOWN` characters (a preset may hold 16 kB of one value)."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 64:
        digits = len(str(abs(value))) if value.bit_length() < 14_000 else int(value.bit_length() * math.log10(2)) + 1
        return f"an integer of {digits} digits"
    try:
        text = repr(value)
    except ValueError:  # (e.g. an integer inside a list, beyond Python's 4300 digits)
        return f"a {type(value).__name__} too long to show"
    return text if len(text) <= SHOWN else f"{text[:SHOWN]}… ({len(text)} characters)"


def finite(name: str, value: Any) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a number, got {shown(value)}") from None
    except OverflowError:  # an integer beyond the largest float (a preset may hold 400 digits)
        raise ValueError(f"{name}: must be a finite number, got {shown(value)}") from None
    if isinstance(value, bool) or not math.isfinite(x):
        raise ValueError(f"{name}: must be a finite number, got {shown(value)}")
    return x


def flag(name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ValueError(f"{name}: must be true or false, got {value!r}")
    return value


def open_interval(name: str, value: Any, lo: float, hi: float) -> float:
    x = finite(name, value)
    if not lo < x < hi:
        raise ValueError(f"{name}: must be in the open interval ({lo:g}, {hi:g}), got {x!r}")
    return x


def positive(name: str, value: Any) -> float:
    x = finite(name, value)
    if not x > 0.0:
        raise ValueError(f"{name}: must be > 0, got {x!r}")
    return x


def nonneg(name: str, value: Any) -> float:
    x = finite(name, value)
    if not x >= 0.0:
        raise ValueError(f"{name}: must be >= 0, got {x!r}")
    return x


def vector(name: str, value: Any, n: int, low: float | None = None, strict: bool = False) -> Vector:
    items = [value] * n if isinstance(value, (int, float)) and not isinstance(value, bool) else value
    try:
        items = list(items)
    except TypeError:
        raise ValueError(f"{name}: must be a number or a sequence of {n} numbers, got {shown(value)}") from None
    if len(items) != n:
        raise ValueError(f"{name}: must have {n} entries (one per joint), got {len(items)}")
    out = tuple(finite(f"{name}[{i}]", x) for i, x in enumerate(items))
    if low is not None:
        for i, x in enumerate(out):
            if x < low or (strict and x == low):
                rule = f"> {low:g}" if strict else f">= {low:g}"
                raise ValueError(f"{name}[{i}]: must be {rule}, got {x!r}")
    return out


def choice(name: str, value: Any, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ValueError(f"{name}: must be one of {', '.join(allowed)}; got {shown(value)}")


def control_rate(value: Any, dt: float) -> str | float:
    if value == "continuous":
        return "continuous"
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            raise ValueError(f"control: must be 'continuous' or a sample rate in Hz, got {shown(value)}") from None
    rate = positive("control", value)
    steps = 1.0 / (rate * dt)
    if steps < 1.0 - 1e-9 or abs(steps - round(steps)) > 1e-6 * steps:
        raise ValueError(
            f"control: a sample rate must be 1/(m·dt) for a whole m >= 1 (dt = {dt:g} s, so at most {1 / dt:g} Hz), got {rate:g} Hz"
        )
    return rate
