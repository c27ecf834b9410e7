"""app/ui/web/logs.py: a websocket handshake that fails (a tab closing while it connects) is one line
on the console, not three chained tracebacks."""
import logging
import subprocess
import sys

from deadlines import DEADLINE

from app.ui.web.logs import OneLine

CLIENT = """
import logging, socket, sys, threading
from app.ui.web.logs import one_line_handshakes
if sys.argv[1] == "one-line":
    one_line_handshakes()
logged = threading.Event()
class Told(logging.StreamHandler):  # prints as the console would, and says it did
    def emit(self, record):
        super().emit(record)
        logged.set()
logging.getLogger("websockets").addHandler(Told(sys.stderr))
from app.ui.server.app import App
app = App(port=0, workers="1")
s = socket.create_connection(("127.0.0.1", app.server.get_port()))
s.sendall(b"GET / HTTP/1.1\\r\\nHost: 127.0.0.1\\r\\nUpgrade: websocket\\r\\n")  # and closes mid-headers
s.close()
assert logged.wait(float(sys.argv[2])), "the server logged nothing"
app.stop()
"""


def test_a_record_with_a_traceback_becomes_one_line_with_its_root_cause():
    try:
        try:
            raise EOFError("connection closed while reading HTTP headers")
        except EOFError as exc:
            raise ValueError("did not receive a valid HTTP request") from exc
    except ValueError:
        record = logging.LogRecord("websockets.server", logging.ERROR, __file__, 1, "opening %s failed", ("handshake",),
                                   sys.exc_info())
    assert OneLine().filter(record)
    assert record.exc_info is None and record.getMessage() == (
        "opening handshake failed: ValueError: did not receive a valid HTTP request "
        "(EOFError: connection closed while reading HTTP headers)")


def test_a_tab_closing_during_its_handshake_is_one_line_on_the_console():
    """The server in a child process, as `python -m app` runs it; the raw client closes half-way
    through its HTTP request. Without the filter websockets prints its tracebacks (the control)."""
    out = {mode: subprocess.run([sys.executable, "-c", CLIENT, mode, str(DEADLINE)], capture_output=True, text=True, timeout=DEADLINE)
           for mode in ("one-line", "raw")}
    assert "Traceback" in out["raw"].stderr and "opening handshake failed" in out["raw"].stderr  # the control
    lines = [line for line in out["one-line"].stderr.splitlines() if "handshake" in line]
    assert lines == [lines[0]] and lines[0].startswith("opening handshake failed: ")
    assert "Traceback" not in out["one-line"].stderr, out["one-line"].stderr
