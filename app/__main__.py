"""``python -m app [--host H] [--port P]`` starts the tsmc-lab server."""
import sys

from .ui.server import main

sys.exit(main())
