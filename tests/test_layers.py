"""The core's folders are its layers: each imports only the ones before it (model and control at
the bottom, then scenario, sim, run, studies), the core never imports the UI, the UI imports only
``app.core``'s public names, and nothing below the scenario looks a robot up by name but the
run's own resolution (``sim/setup.py``). The UI's folders are layers too (web, views, then jobs and
live side by side, tab, server), and none of its modules is over 500 lines. Read from the source
(ast), nothing is run."""
import ast
import pathlib

import app.core

ROOT = pathlib.Path(__file__).resolve().parents[1]
CORE = ROOT / "app" / "core"
LAYERS = {"model": 0, "control": 0, "scenario": 1, "sim": 2, "run": 3, "studies": 4}
UI = ROOT / "app" / "ui"
UI_LAYERS = {"web": 0, "views": 1, "jobs": 2, "live": 2, "tab": 3, "server": 4}  # app/ui/__init__.py says why
UI_MODULE_LINES = 500
LOOKUPS = {"robot_spec", "load_arm", "joint_limits"}  # a robot's name turned into its data


def _modules(folder: pathlib.Path):
    for path in sorted(folder.rglob("*.py")):
        yield path, ast.parse(path.read_text())


def _imported(path: pathlib.Path, tree: ast.AST):
    """(dotted module under app, names) of every import in ``path``, relative ones resolved."""
    package = list(path.relative_to(ROOT).with_suffix("").parts[:-1])
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, ()
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            module = ".".join(base + ([node.module] if node.module else []))
            yield module, tuple(a.name for a in node.names)


def _layer(module: str, package: str = "core") -> str | None:
    parts = module.split(".")
    return parts[2] if parts[:2] == ["app", package] and len(parts) > 2 else None


def test_every_core_module_sits_in_a_layer():
    for path, _ in _modules(CORE):
        rel = path.relative_to(CORE).parts
        assert len(rel) == 1 and rel[0] == "__init__.py" or rel[0] in LAYERS, f"{path} is in no layer"


def _upward(folder: pathlib.Path, package: str, layers: dict[str, int]) -> list[str]:
    """The imports in ``folder`` (app.<package>) of a layer that is not below the importer's
    (its own layer is fine); an import of app.<package> outside every layer fails at once."""
    bad = []
    for path, tree in _modules(folder):
        own = path.relative_to(folder).parts[0]
        if own == "__init__.py":
            continue
        for module, _ in _imported(path, tree):
            other = _layer(module, package)
            if other is None:
                continue
            assert other in layers, f"{path} imports {module}, in no layer"
            if other != own and layers[other] >= layers[own]:
                bad.append(f"{path.relative_to(ROOT)} ({own}) imports {module} ({other})")
    return bad


def test_each_layer_imports_only_the_layers_before_it():
    bad = _upward(CORE, "core", LAYERS)
    assert not bad, "\n".join(bad)


def test_the_core_never_imports_the_ui():
    for path, tree in _modules(CORE):
        for module, _ in _imported(path, tree):
            assert not (module.startswith("app.ui") or module == "app"), f"{path} imports {module}"


def test_the_ui_imports_only_the_public_names_of_app_core():
    public = set(app.core.__all__)
    for path, tree in _modules(ROOT / "app" / "ui"):
        for module, names in _imported(path, tree):
            if module.startswith("app.core"):
                assert module == "app.core", f"{path.relative_to(ROOT)} imports {module}: use `from ..core import`"
                assert set(names) <= public, f"{path.relative_to(ROOT)} imports {set(names) - public}, not public"


def test_every_public_name_resolves():
    for name in app.core.__all__:
        assert getattr(app.core, name) is not None, name


def test_below_the_scenario_only_the_run_setup_looks_a_robot_up_by_name():
    calls = []
    for path, tree in _modules(CORE):
        layer = path.relative_to(CORE).parts[0]
        if layer not in ("sim", "run", "studies"):
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in LOOKUPS:
                calls.append((str(path.relative_to(ROOT)), node.func.id))
    assert calls == [("app/core/sim/setup.py", "load_arm")], calls


def test_every_ui_module_sits_in_a_layer():
    for path, _ in _modules(UI):
        rel = path.relative_to(UI).parts
        assert rel == ("__init__.py",) or (len(rel) == 2 and rel[0] in UI_LAYERS), f"{path} is in no layer of app/ui"


def test_each_ui_layer_imports_only_the_layers_below_it():
    """Side by side layers (jobs, live) do not import each other; a layer may import itself."""
    bad = _upward(UI, "ui", UI_LAYERS)
    assert not bad, "\n".join(bad)


def test_no_ui_module_is_over_500_lines():
    long = {str(path.relative_to(ROOT)): n for path, _ in _modules(UI)
            if (n := len(path.read_text().splitlines())) > UI_MODULE_LINES}
    assert not long, long
