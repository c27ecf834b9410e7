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
import textwrap
import zlib
from typing import Any

from ..model.robots import robot_spec
from .cases import beta_reading, controller_label, gains_text, noise_level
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


# The case as code: one list of cells, written out as a script (to_script) or a notebook
# (to_notebook). Each is (what it does, its code); the code is a str.format template ({preset}).
CELLS: tuple[tuple[str, str], ...] = (
    ("The case: every field of the scenario (app.core.Scenario; units in its docstring)", '''
import matplotlib.pyplot as plt
from app.core import from_preset_json, predict, simulate, simulate_accurate

PRESET = r"""
{preset}
"""
scenario = from_preset_json(PRESET)
'''),
    ("The fixed-step run the app shows (RK4, dt = scenario.dt)", '''
result = simulate(scenario)
print(result.status, result.message)
'''),
    ("Its metrics per joint, as the app's table shows them (band for t_σ, t_e: scenario.band, held 0.5 s)", '''
METRICS = (("iae", "IAE (rad·s)"), ("tv", "TV (N·m)"), ("l2", "2-norm (N·m·s^½)"), ("t_sigma", "t_σ (s)"),
           ("t_e", "t_e (s)"), ("max_tau", "peak |τ| (N·m)"))
print(f"{{'metric':<18}}" + "".join(f"{{f'joint {{j}}':>12}}" for j in range(1, scenario.dof + 1)))
for key, name in METRICS:
    print(f"{{name:<18}}" + "".join(f"{{m[key]:>12.4g}}" for m in result.metrics))
'''),
    ("The continuous-time solution (the app's accuracy check): TV and the 2-norm where RK4 misstates them", '''
accurate = simulate_accurate(scenario)
for j, (m, a) in enumerate(zip(result.metrics, accurate.metrics), 1):
    print(f"joint {{j}}: TV {{m['tv']:.4g}} (RK4) / {{a['tv']:.4g}} (continuous-time), "
          f"2-norm {{m['l2']:.4g}} / {{a['l2']:.4g}}")
'''),
    ("What the model predicts (t_σ, t_e on the nominal plant; the steady offset and the bound)", '''
for j, p in enumerate(predict(scenario), 1):
    print(f"joint {{j}}: " + ", ".join(f"{{k}} = {{v:.4g}}" for k, v in p.items()))
'''),
    ("The time series, per joint: q against its reference q_d (dashed), e, σ and τ", '''
# result.t (s); result.q, result.q_ref, result.e, result.sigma (rad); result.tau_cmd (N·m): a column per joint
fig, axes = plt.subplots(4, 1, sharex=True, figsize=(8, 9), layout="constrained")
colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
for j in range(scenario.dof):
    c = colors[j % len(colors)]
    axes[0].plot(result.t, result.q[:, j], color=c, label=f"joint {{j + 1}}")
    axes[0].plot(result.t, result.q_ref[:, j], color=c, linestyle="--", linewidth=1)
    for ax, y in zip(axes[1:], (result.e, result.sigma, result.tau_cmd)):
        ax.plot(result.t, y[:, j], color=c)
for ax, label in zip(axes, ("q, q_d (rad)", "e (rad)", "σ (rad)", "τ (N·m)")):
    ax.set_ylabel(label)
    ax.grid(alpha=0.3)
axes[0].legend(loc="best")
axes[-1].set_xlabel("t (s)")
plt.show()
'''),
)

SCRIPT_HEAD = '''"""{title}

{words}

The case as it was set in tsmc-lab, as code: run it in the project's environment
(`python {name}`), or open it in VS Code, where each `# %%` is a cell (the app's "notebook"
button gives the same cells as a Jupyter notebook). Every name comes from `app.core` (README,
"Python API").
"""
'''

NOTEBOOK_HEAD = """# {title}

{words}

This notebook rebuilds the case with tsmc-lab's Python API (`app.core`, README "Python API"), runs it,
prints its metrics as the app's table does and plots what the app plots. It needs tsmc-lab installed
(`pip install -e .` in its checkout) and Jupyter (`pip install jupyter`, then `jupyter lab {name}`)."""


def case_title(sc: Scenario) -> str:
    """The case's title: its robot and its controller."""
    return f"tsmc-lab case: {robot_spec(sc.robot).title}, {controller_label(sc)}"


def case_words(sc: Scenario) -> str:
    """The case in two sentences: the arm, the law, the control, the plant, noise, limits, duration;
    then the gains (:func:`~app.core.scenario.cases.gains_text`)."""
    control = "continuous control" if sc.control == "continuous" else f"control sampled at {sc.control:g} Hz"
    plant = ("the controller's own model (exact)" if sc.plant == "nominal"
             else f"the true arm (off the controller's model by the uncertainty × u, u = {sc.uncertainty:g})")
    extras = [x for x, on in (("torque limits", sc.saturate), ("joint friction", sc.friction)) if on]
    return (f"{robot_spec(sc.robot).title} under the {controller_label(sc)}, {control}, driving {plant}, "
            f"noise × {noise_level(sc):g} of the preset's" + (f", with {' and '.join(extras)}" if extras else "")
            + f", for {sc.duration:g} s. Gains: {gains_text(sc)}"
            + (f", {beta_reading(sc)}." if sc.controller.startswith("tsm") else "."))


def _cells(sc: Scenario) -> list[tuple[str, str]]:
    """(what, code) per cell, the preset of ``sc`` filled in."""
    text = to_preset_json(sc)
    if '"""' in text:  # cannot happen for JSON of a Scenario (strings are escaped), but never emit broken code
        raise ValueError("preset: cannot be embedded in a script")
    return [(what, code.format(preset=text).strip("\n")) for what, code in CELLS]


def to_script(sc: Scenario, name: str = "case.py", title: str = "") -> str:
    """The case ``sc`` as a Python script (Jupytext's percent format: each ``# %%`` is a notebook
    cell): the preset, the run, its metrics table, the continuous-time check, the predictions, and
    plots of q against q_d, e, σ and τ. ``name`` is the file name it says to run."""
    head = SCRIPT_HEAD.format(title=title or case_title(sc), words=textwrap.fill(case_words(sc), 96), name=name)
    return head + "".join(f"# %% {what}\n{code}\n\n" for what, code in _cells(sc)).rstrip("\n") + "\n"


def to_notebook(sc: Scenario, name: str = "case.ipynb", title: str = "") -> str:
    """The case ``sc`` as a Jupyter notebook (nbformat 4, JSON): a title saying the case in
    words, then the cells of :func:`to_script`, each after a line saying what it does."""
    import nbformat.v4 as nbf  # a dependency of the package; imported here so that app.core stays light

    cells = [nbf.new_markdown_cell(NOTEBOOK_HEAD.format(title=title or case_title(sc), words=case_words(sc), name=name))]
    for what, code in _cells(sc):
        cells += [nbf.new_markdown_cell(f"### {what}"), nbf.new_code_cell(code)]
    nb = nbf.new_notebook(cells=cells, metadata={
        "kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"},
        "language_info": {"name": "python"},
    })
    return nbf.writes(nb)  # validated against the nbformat schema
