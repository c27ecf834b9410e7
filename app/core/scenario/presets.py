"""Presets: a full scenario saved as JSON, or packed into a short code for a link.

A preset file is ``{"tsmc_lab_preset": 1, "scenario": {...Scenario fields...}}`` (plus an
optional ``"note"``). A preset *code* is the same JSON, zlib-compressed and base64url-encoded
(URL-safe, no padding), so a teacher can hand students a link to a prepared case. Decoding never
inflates more than :data:`MAX_JSON` bytes and every field is validated by :class:`Scenario`;
anything wrong raises ``ValueError`` saying what.
"""
from __future__ import annotations

import base64
import binascii
import json
import re
import zlib
from typing import Any

from .definition import Scenario

VERSION = 1
MAX_JSON = 16_384  # bytes of JSON a preset may hold
MAX_CODE = 8_192  # characters of a preset code
CODE_CHARS = re.compile(r"[A-Za-z0-9_-]+")


def preset_document(sc: Scenario, note: str = "") -> dict[str, Any]:
    doc: dict[str, Any] = {"tsmc_lab_preset": VERSION, "scenario": sc.to_dict()}
    if note:
        doc["note"] = note
    return doc


def to_preset_json(sc: Scenario, note: str = "") -> str:
    return json.dumps(preset_document(sc, note), indent=1)


def from_preset_json(text: str | bytes) -> Scenario:
    """The scenario of a preset file (``ValueError`` if it is not one)."""
    if len(text) > MAX_JSON:
        raise ValueError(f"preset: larger than {MAX_JSON} bytes")
    try:
        doc = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"preset: not JSON ({exc})") from None
    except ValueError:  # an integer of more than Python's 4300 digits
        raise ValueError("preset: holds a number too long to be one (more than 4300 digits)") from None
    except RecursionError:
        raise ValueError("preset: nested too deeply to be a tsmc-lab preset") from None
    if not isinstance(doc, dict) or doc.get("tsmc_lab_preset") != VERSION or not isinstance(doc.get("scenario"), dict):
        raise ValueError(f'preset: expected {{"tsmc_lab_preset": {VERSION}, "scenario": {{...}}}}')
    try:
        return Scenario.from_dict(doc["scenario"])
    except (TypeError, RecursionError) as exc:  # e.g. a field given a nested object
        raise ValueError(f"preset: {exc}") from None


def encode(sc: Scenario) -> str:
    """A URL-safe code for ``sc``."""
    raw = json.dumps(preset_document(sc), separators=(",", ":")).encode()
    return base64.urlsafe_b64encode(zlib.compress(raw, 9)).decode().rstrip("=")


def decode(code: str) -> Scenario:
    """The scenario of a code made by :func:`encode` (``ValueError`` if it is not one)."""
    code = code.strip()
    if not code or len(code) > MAX_CODE:
        raise ValueError(f"preset code: must be 1 to {MAX_CODE} characters")
    if not CODE_CHARS.fullmatch(code):
        raise ValueError("preset code: not a tsmc-lab preset code (letters, digits, - and _ only)")
    try:
        packed = base64.b64decode(code + "=" * (-len(code) % 4), altchars=b"-_", validate=True)
        inflater = zlib.decompressobj()
        raw = inflater.decompress(packed, MAX_JSON + 1)
    except (binascii.Error, ValueError, zlib.error):
        raise ValueError("preset code: not a tsmc-lab preset code") from None
    if len(raw) > MAX_JSON or inflater.unconsumed_tail:
        raise ValueError(f"preset code: expands beyond {MAX_JSON} bytes")
    if not raw:
        raise ValueError("preset code: not a tsmc-lab preset code")
    return from_preset_json(raw)


SCRIPT = '''"""{title}

The case as it was set in tsmc-lab, as code: run it in the project's environment
(`python {name}`), or open it in Jupyter or VS Code, where each `# %%` is a cell. Every name
comes from `app.core` (README, "Python API").
"""
# %% The case: every field of the scenario (app.core.Scenario; units in its docstring)
from app.core import from_preset_json, predict, simulate, simulate_accurate

PRESET = r"""
{preset}
"""
scenario = from_preset_json(PRESET)

# %% The fixed-step run the app shows (RK4, dt = scenario.dt), its metrics per joint
result = simulate(scenario)
print(result.status, result.message)
for j, m in enumerate(result.metrics, 1):
    print(f"joint {{j}}: " + ", ".join(f"{{k}} = {{v:.4g}}" for k, v in m.items()))

# %% The continuous-time solution (the app's accuracy check): TV and the 2-norm where RK4 misstates them
accurate = simulate_accurate(scenario)
for j, (m, a) in enumerate(zip(result.metrics, accurate.metrics), 1):
    print(f"joint {{j}}: TV {{m['tv']:.4g}} (RK4) / {{a['tv']:.4g}} (continuous-time), "
          f"2-norm {{m['l2']:.4g}} / {{a['l2']:.4g}}")

# %% What the model predicts (t_sigma, t_e on the nominal plant; the steady offset and the bound)
for j, p in enumerate(predict(scenario), 1):
    print(f"joint {{j}}: " + ", ".join(f"{{k}} = {{v:.4g}}" for k, v in p.items()))

# %% The time series: result.t (s), result.q, result.e, result.sigma (rad), result.tau_cmd (N·m), one column per joint
try:
    import matplotlib.pyplot as plt  # not a dependency of tsmc-lab: pip install matplotlib to draw
except ImportError:
    plt = None
if plt is not None:
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 7))
    for ax, (label, y) in zip(axes, (("e (rad)", result.e), ("σ (rad)", result.sigma), ("τ (N·m)", result.tau_cmd))):
        ax.plot(result.t, y)
        ax.set_ylabel(label)
    axes[-1].set_xlabel("t (s)")
    plt.show()
'''


def to_script(sc: Scenario, name: str = "case.py", title: str = "") -> str:
    """The case ``sc`` as a Python script (Jupytext's percent format: each ``# %%`` is a notebook
    cell): the preset, the run and its metrics, the continuous-time check, the predictions, and a
    plot of e, σ and τ where matplotlib is installed. ``name`` is the file name it says to run."""
    text = to_preset_json(sc)
    if '"""' in text:  # cannot happen for JSON of a Scenario (strings are escaped), but never emit broken code
        raise ValueError("preset: cannot be embedded in a script")
    return SCRIPT.format(title=title or f"tsmc-lab case: {sc.robot}, {sc.controller}", name=name, preset=text)
