"""The case as code (app.core.to_script): the script a teacher downloads runs as it is and prints
the run the app made."""
import dataclasses
import subprocess
import sys
import pathlib

from deadlines import DEADLINE

from app.core import opening_scenario, simulate, to_script

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_the_downloaded_script_reproduces_the_run(tmp_path):
    sc = dataclasses.replace(opening_scenario("puma560"), k2=(7.0, 8.0, 9.0), duration=2.0, seed=5)
    path = tmp_path / "case.py"
    path.write_text(to_script(sc, name=path.name))
    compile(path.read_text(), str(path), "exec")  # valid Python
    out = subprocess.run([sys.executable, str(path)], cwd=ROOT, capture_output=True, text=True, timeout=DEADLINE,
                         env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"})
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    res = simulate(sc)
    assert lines[0].startswith(res.status)
    for j, m in enumerate(res.metrics, 1):  # the fixed-step metrics, as printed by the script
        line = next(x for x in lines if x.startswith(f"joint {j}: iae"))
        assert f"iae = {m['iae']:.4g}" in line and f"t_e = {m['t_e']:.4g}" in line
    assert sum("(continuous-time)" in x for x in lines) == 3  # the accuracy check, per joint
    assert sum("offset = " in x for x in lines) == 3  # the predictions
    assert text_cells(path.read_text()) == 5


def text_cells(text: str) -> int:
    return sum(line.startswith("# %%") for line in text.splitlines())
