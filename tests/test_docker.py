"""No Docker engine runs here: run the Dockerfile's install and start commands in a fresh
virtual environment instead, and check that the server answers HTTP and the health check."""
import json
import pathlib
import re
import shlex
import socket
import subprocess
import sys
import time
import urllib.request

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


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
    assert "CMD python" in d["health"]


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_dockerfile_commands_install_and_serve(tmp_path):
    d = dockerfile()
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = str(venv / "bin" / "python")
    for cmd in d["run"]:
        if cmd.startswith("pip "):
            subprocess.run([py, "-m", *shlex.split(cmd)], cwd=ROOT, check=True, capture_output=True, timeout=900)
    port = free_port()
    cmd = [py if c == "python" else c for c in d["cmd"]]
    cmd[cmd.index("--port") + 1] = str(port)
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        body = None
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and body is None:
            try:
                body = urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2).read()
            except OSError:
                assert proc.poll() is None, proc.stdout.read()
                time.sleep(0.5)
        assert body is not None and b"<html" in body.lower()
        health = re.search(r'CMD python -c "(.*)"', d["health"]).group(1).replace(":8080", f":{port}")
        subprocess.run([py, "-c", health], check=True, timeout=10)
    finally:
        proc.terminate()
        proc.wait(10)
