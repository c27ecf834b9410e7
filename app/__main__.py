"""``python -m app [--host H] [--port P]`` starts the tsmc-lab server."""
import sys

from .ui.cli import main

if __name__ == "__main__":  # simulation worker processes (spawn) import this module too
    sys.exit(main())
