"""The core's folders are its layers: each imports only the ones before it (model and control at
the bottom, then scenario, sim, run, studies), the core never imports the UI, the UI imports only
``app.core``'s public names, and nothing below the scenario looks a robot up by name but the
run's own resolution (``sim/setup.py``). Read from the source (ast), nothing is run."""
import ast
import pathlib

import app.core

ROOT = pathlib.Path(__file__).resolve().parents[1]
CORE = ROOT / "app" / "core"
LAYERS = {"model": 0, "control": 0, "scenario": 1, "sim": 2, "run": 3, "studies": 4}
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


def _layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[2] if parts[:2] == ["app", "core"] and len(parts) > 2 else None


def test_every_core_module_sits_in_a_layer():
    for path, _ in _modules(CORE):
        rel = path.relative_to(CORE).parts
        assert len(rel) == 1 and rel[0] == "__init__.py" or rel[0] in LAYERS, f"{path} is in no layer"


def test_each_layer_imports_only_the_layers_before_it():
    bad = []
    for path, tree in _modules(CORE):
        own = path.relative_to(CORE).parts[0]
        if own == "__init__.py":
            continue
        for module, _ in _imported(path, tree):
            other = _layer(module)
            if other is None:
                assert not module.startswith("app.ui"), f"{path} imports the UI ({module})"
                continue
            if other != own and LAYERS[other] >= LAYERS[own]:
                bad.append(f"{path.relative_to(ROOT)} ({own}) imports {module} ({other})")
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
