"""The case as code (app.core.to_script, to_notebook): the script and the notebook a teacher
downloads run as they are and show the run the app made; both are written from one list of cells."""
import dataclasses
import json
import math
import pathlib
import subprocess
import sys

import nbformat
from deadlines import DEADLINE
from nbclient import NotebookClient

from app.core import opening_scenario, simulate, to_notebook, to_script
from app.core.scenario.presets import case_words

ROOT = pathlib.Path(__file__).resolve().parents[1]
CASE = dataclasses.replace(opening_scenario("puma560"), k2=(7.0, 8.0, 9.0), duration=2.0, seed=5)
SHOWN = ("iae", "tv", "l2", "t_sigma", "t_e", "max_tau")  # the metrics table's rows, as the app's


def test_the_downloaded_script_reproduces_the_run(tmp_path):
    path = tmp_path / "case.py"
    path.write_text(to_script(CASE, name=path.name))
    compile(path.read_text(), str(path), "exec")  # valid Python
    out = subprocess.run([sys.executable, str(path)], cwd=ROOT, capture_output=True, text=True, timeout=DEADLINE,
                         env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"})
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    res = simulate(CASE)
    assert lines[0].startswith(res.status)
    assert_table(out.stdout, res.metrics)
    assert sum("(continuous-time)" in x for x in lines) == 3  # the accuracy check, per joint
    assert sum("offset = " in x for x in lines) == 3  # the predictions
    assert text_cells(path.read_text()) == 6


def test_the_downloaded_notebook_runs_and_shows_the_tabs_metrics(tmp_path, monkeypatch):
    """The notebook executes in a Jupyter kernel of this interpreter (nbclient) and its run's
    metrics are the app's, to rounding (the same computation)."""
    nb = nbformat.reads(to_notebook(CASE, name="case.ipynb"), as_version=4)
    nbformat.validate(nb)
    title = nb.cells[0]
    assert title.cell_type == "markdown" and title.source.startswith("# tsmc-lab case: PUMA 560")
    assert case_words(CASE) in title.source and "pip install -e ." in title.source
    assert "k2 = (7, 8, 9)" in title.source  # the gains that make the case (the title said the law only)
    code = [c.source for c in nb.cells if c.cell_type == "code"]
    script = to_script(CASE)
    assert len(code) == text_cells(script) and all(c in script for c in code)  # the script's cells, one source
    nb.cells.append(nbformat.v4.new_code_cell("import json; print(json.dumps(result.metrics))"))  # the test's probe
    kernels = tmp_path / "jupyter" / "kernels" / "python3"  # "python3" is this interpreter, wherever it runs
    kernels.mkdir(parents=True)
    (kernels / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "Python 3 (tsmc-lab tests)", "language": "python"}))
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path / "jupyter"))  # searched before the user's kernels
    monkeypatch.setenv("PYTHONPATH", str(ROOT))  # this checkout's app, whatever is installed
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    NotebookClient(nb, timeout=DEADLINE, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}}).execute()
    outputs = [c.outputs for c in nb.cells if c.cell_type == "code"]
    assert not [o for out in outputs for o in out if o.output_type == "error"]
    res = simulate(CASE)
    assert_table("".join(o.text for o in outputs[2] if o.output_type == "stream"), res.metrics)
    assert any("image/png" in o.get("data", {}) for o in outputs[5])  # the plots, drawn
    shown = json.loads(outputs[-1][0].text)
    for mine, theirs in zip(shown, res.metrics, strict=True):
        for key in theirs:
            assert math.isclose(mine[key], theirs[key], rel_tol=1e-12), key


def assert_table(text: str, metrics: list[dict]) -> None:
    """The metrics table as printed: a row per metric, a column per joint (4 significant digits)."""
    lines = text.splitlines()
    head = next(x for x in lines if x.startswith("metric"))
    assert head.split()[1:] == [w for j in range(1, len(metrics) + 1) for w in ("joint", str(j))]
    rows = [x for x in lines if x.startswith(("IAE", "TV", "2-norm", "t_σ", "t_e", "peak"))]
    assert len(rows) == len(SHOWN)
    for row, key in zip(rows, SHOWN):
        assert row.split()[-len(metrics):] == [f"{m[key]:.4g}" for m in metrics], row


def text_cells(text: str) -> int:
    return sum(line.startswith("# %%") for line in text.splitlines())
