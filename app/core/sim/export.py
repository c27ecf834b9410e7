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


def to_json(res: Result, predictions: list[dict] | None = None, accurate: list[dict] | None = None,
            flags: list[dict] | None = None) -> str:
    """Scenario, status, metrics and the model's predictions (:func:`app.core.studies.theory.predict`,
    if given); non-finite times are written as "inf". With the accuracy check's ``accurate``
    metrics and ``flags`` (per joint and metric: does the fixed step agree within 2 %?,
    :func:`app.core.sim.accuracy.agreement`), also ``accuracy_check``: those two, the artefacts by
    name and ``metrics_shown``, the values the page shows (the accurate one where the fixed step
    was off, as its table does); without them ``accuracy_check`` says it has not run."""
    doc = {
        "scenario": res.scenario.to_dict(),
        "status": res.status,
        "message": res.message,
        "method": res.method,
        "t_end": res.t_end,
        "metrics": res.metrics,
        "predictions": predictions if predictions is not None else res.theory,
        "accuracy_check": _check(res, accurate, flags),
    }
    return json.dumps(_clean(doc), indent=1)


def _check(res: Result, accurate: list[dict] | None, flags: list[dict] | None) -> dict:
    if accurate is None or flags is None:
        return {"run": False}
    shown = [{k: (accurate[j][k] if not flags[j].get(k, True) else v) for k, v in m.items()} for j, m in enumerate(res.metrics)]
    artefacts = [f"{k} joint {j + 1}" for j, row in enumerate(flags) for k, ok in row.items() if not ok]
    return {"run": True, "tolerance": "2 %", "agrees": flags, "accurate_metrics": accurate, "artefacts": artefacts,
            "metrics_shown": shown}
