"""Safe defaults: loopback unless told otherwise, robots only from a fixed list, no tunnel."""
import pathlib

import pytest

from app.core import ROBOT_NAMES, robot_spec
from app.ui.server.cli import main
from app.ui.tab.controls import ROBOT_MENU
from app.ui.server.app import App

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_binds_loopback_by_default():
    app = App(port=0)
    try:
        assert app.host == "127.0.0.1" and app.url.startswith("http://127.0.0.1:")
    finally:
        app.stop()


def test_cli_defaults_and_busy_port(capsys):
    app = App(port=0)
    try:
        assert main(["--port", str(app.port)]) == 2
        assert "already in use" in capsys.readouterr().err
    finally:
        app.stop()


@pytest.mark.parametrize("name", ["../robots/planar_rr", "/etc/passwd", "planar_rr/../puma560", "PUMA560"])
def test_a_robot_is_a_name_from_the_fixed_list_never_a_path(name):
    with pytest.raises(ValueError, match="robot: unknown robot"):
        robot_spec(name)


def test_the_browser_chooses_among_titles_only():
    """Each menu has one distinct entry per robot and per controller (the page maps the text back)."""
    from app.core import CONTROLLERS
    from app.ui.tab.controls import CONTROLLER_MENU
    assert set(ROBOT_MENU) == set(ROBOT_NAMES) and len(set(ROBOT_MENU.values())) == len(ROBOT_NAMES)
    assert set(CONTROLLER_MENU) == set(CONTROLLERS) and len(set(CONTROLLER_MENU.values())) == len(CONTROLLERS)


def test_no_share_tunnel():
    for path in (ROOT / "app").rglob("*.py"):
        assert "request_share_url" not in path.read_text(), path
