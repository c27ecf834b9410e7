"""``python -m app [--host H] [--port P]`` starts the tsmc-lab server.

Once :func:`main` has returned, the app has closed everything it started (sessions, worker
processes, dask, the web server, its scratch directory), so the process ends at once with
main's code (``os._exit`` after flushing): a thread a library left behind cannot hold a
stopping server (``docker stop``) until it is killed.
"""
import os
import sys

from .ui.server.cli import main

if __name__ == "__main__":  # simulation worker processes (spawn) import this module too
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
