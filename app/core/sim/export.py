"""Export a run: CSV time series and JSON (scenario + metrics + status)."""
from __future__ import annotations

import io
import json
import math

import numpy as np

from .result import Result

SIGNALS = ("q", "v", "q_ref", "v_ref", "e", "ed", "sigma", "tau_cmd", "tau")


def to_csv(res: Result) -> str:
    """Columns t, then q1..qn, v1..vn, q_ref…, e…, ed…, sigma…, tau_cmd…, tau… (SI units)."""
    n = res.scenario.dof
    header = ["t"] + [f"{name}{j + 1}" for name in SIGNALS for j in range(n)]
    table = np.column_stack([res.t] + [getattr(res, name) for name in SIGNALS])
    buf = io.StringIO()
    buf.write(",".join(header) + "\n")
    np.savetxt(buf, table, delimiter=",", fmt="%.10g")
    return buf.getvalue()


def _clean(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    return x


def to_json(res: Result, predictions: list[dict] | None = None) -> str:
    """Scenario, status, metrics and the model's predictions (:func:`app.core.studies.theory.predict`,
    if given); non-finite times are written as "inf"."""
    doc = {
        "scenario": res.scenario.to_dict(),
        "status": res.status,
        "message": res.message,
        "method": res.method,
        "t_end": res.t_end,
        "metrics": res.metrics,
        "predictions": predictions if predictions is not None else res.theory,
    }
    return json.dumps(_clean(doc), indent=1)
