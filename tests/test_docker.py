"""No Docker engine runs here: run the Dockerfile's install and start commands in a fresh
virtual environment instead, and check what `docker run` and `docker stop` would see: the
server answers the printed address (with the token of ``-e TSMC_LAB_TOKEN``) and nothing
without it, the health check passes, SIGTERM stops it with exit code 0."""
import json
import re
import signal
import subprocess
import urllib.error
import urllib.request

import pytest
from serving import READY, ROOT, Served, free_port, fresh_venv, run_pip

TOKEN = "token-given-with-docker-run-e"


def dockerfile():
    text = (ROOT / "Dockerfile").read_text().replace("\\\n", " ")
    lines = [line.strip() for line in text.splitlines() if line.strip() and not line.startswith("#")]
    return {
        "from": next(line.split()[1] for line in lines if line.startswith("FROM ")),
        "run": [line[4:] for line in lines if line.startswith("RUN ")],
        "user": next(line.split()[1] for line in lines if line.startswith("USER ")),
        "expose": [line.split()[1] for line in lines if line.startswith("EXPOSE ")],
        "health": next(line for line in lines if line.startswith("HEALTHCHECK ")),
        "cmd": json.loads(next(line for line in lines if line.startswith("CMD "))[4:]),
    }


def test_dockerfile_is_slim_non_root_and_binds_all_interfaces():
    d = dockerfile()
    assert "slim" in d["from"] and d["user"] not in ("root", "0")
    assert d["expose"] == ["8080"]
    assert d["cmd"] == ["python", "-m", "app", "--host", "0.0.0.0", "--port", "8080"]
    assert "CMD python" in d["health"] and "127.0.0.1:8080/healthz" in d["health"]  # needs no token
    assert "-e TSMC_LAB_TOKEN=" in (ROOT / "Dockerfile").read_text()


@pytest.mark.slow
def test_dockerfile_commands_install_and_serve(tmp_path):
    d = dockerfile()
    py = fresh_venv(tmp_path)
    for cmd in d["run"]:
        if cmd.startswith("pip "):
            run_pip(py, cmd)
    build = [cmd for cmd in d["run"] if cmd.startswith("python -m app.core.sim.kernel.build")]
    assert build, "the image builds the compiled kernel"
    built = subprocess.run([py, *build[0].split()[1:]], capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert built.returncode == 0 and built.stdout.strip().endswith(".so"), built.stderr
    port = free_port()
    cmd = [py if c == "python" else c for c in d["cmd"]]
    cmd[cmd.index("--port") + 1] = str(port)
    served = Served(cmd, cwd=tmp_path, env={"PATH": "/usr/bin:/bin", "TSMC_LAB_TOKEN": TOKEN})
    try:
        served.wait_for(READY)
        printed = f"http://127.0.0.1:{port}/?token={TOKEN}"
        served.wait_for(printed)
        assert printed in served.stdout.splitlines()[-1], served.stdout
        assert "kernel: compiled C++" in served.stdout, served.stdout
        assert b"<html" in urllib.request.urlopen(printed, timeout=10).read().lower()
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10)
        assert refused.value.code == 403
        health = re.search(r'CMD python -c "(.*)"', d["health"]).group(1).replace(":8080", f":{port}")
        subprocess.run([py, "-c", health], check=True, timeout=10)
    finally:
        code = served.stop(signal.SIGTERM)  # what `docker stop` sends
    assert code == 0 and "Traceback" not in served.stderr, served.stderr
