"""The arrows point down: no module imports a higher layer, the library never imports apps, and
every function-local import of ama-pin is one of the few listed here with its reason.

Layers, lowest first (a module may import its own package and any lower layer):

    core → model → planning | control → sim | hardware → records | learned → experiment → viz
    → bench → cli

``planning`` and ``control`` are peers and do not import each other (the joint reference they
share is a protocol of ``core``); so are ``sim`` and ``hardware`` (the motor emulator drives the
simulated plant it is handed, through its methods, without importing it).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "ama_pin"

LAYERS = {"core": 0, "model": 1, "planning": 2, "control": 2, "sim": 3, "hardware": 3,
          "records": 4, "learned": 4, "experiment": 5, "viz": 6, "bench": 7, "cli": 8}
TOP_LEVEL = {"ama_pin": 9, "ama_pin.__main__": 9}  # the package itself and ``python -m``

# Function-local imports of ama-pin modules that stay local, each with the reason:
# (importing module, imported module) → why it is deferred.
LOCAL_IMPORTS_ALLOWED: dict[tuple[str, str], str] = {
    ("ama_pin.cli.run", "ama_pin.experiment.identified"):
        "only `ama run --model`: identification's modules stay off the default run (~40 ms)",
    ("ama_pin.cli.run", "ama_pin.experiment.tuning"):
        "only `ama run --tuned`: tuning and its process pool stay off the default run",
}

# Third-party imports that must stay function-local (optional or heavy dependencies; scipy:
# ~1 s to import, used by identification and training only):
OPTIONAL_DEPENDENCIES = {"can", "meshcat", "scipy", "playwright", "matplotlib", "dask",
                         "distributed", "crocoddyl", "numba", "mcap", "foxglove", "optuna"}


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _layer(module: str) -> int:
    if module in TOP_LEVEL:
        return TOP_LEVEL[module]
    sub = module.split(".")[1]
    if sub not in LAYERS:
        raise AssertionError(f"{module}: package ama_pin.{sub} has no layer in LAYERS")
    return LAYERS[sub]


def _package(module: str) -> str:
    return ".".join(module.split(".")[:2])


def _imports(path: Path):
    """(imported module, line, is function-local) for every import in ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    module = _module_name(path)
    local_nodes = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for inner in ast.walk(node):
                if isinstance(inner, (ast.Import, ast.ImportFrom)):
                    local_nodes.add(id(inner))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno, id(node) in local_nodes
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative import: resolve against this module's package
                base = module.split(".")
                if path.name != "__init__.py":
                    base = base[:-1]
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            names = [f"{target}.{a.name}" for a in node.names]
            yield (target, node.lineno, id(node) in local_nodes) if target != "ama_pin" else None
            for name in names if target == "ama_pin" else ():
                yield name, node.lineno, id(node) in local_nodes


def _all_imports():
    for path in sorted(PACKAGE.rglob("*.py")):
        for item in _imports(path):
            if item is not None:
                yield _module_name(path), *item


def _resolve(target: str) -> str:
    """The module an ``ama_pin`` import names (``ama_pin.core.io.write_text_atomic`` → its module)."""
    parts = target.split(".")
    while parts:
        candidate = PACKAGE.parent.joinpath(*parts)
        if candidate.with_suffix(".py").is_file() or (candidate / "__init__.py").is_file():
            return ".".join(parts)
        parts.pop()
    return target


def test_every_package_has_a_layer():
    """Each subpackage of ama_pin is listed in LAYERS (a new package must take its place)."""
    subs = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()}
    assert subs - {"data"} <= set(LAYERS), sorted(subs - set(LAYERS))


def test_no_module_imports_a_higher_layer_or_a_peer():
    """Module-level and function-local imports alike point to the same package or lower."""
    bad = []
    for module, target, line, _local in _all_imports():
        if not target.startswith("ama_pin"):
            continue
        target = _resolve(target)
        if _package(target) == _package(module) or target == "ama_pin":
            continue
        if _layer(target) >= _layer(module):
            bad.append(f"{module}:{line} imports {target}")
    assert not bad, "\n".join(bad)


def test_the_library_never_imports_apps():
    """No module of ama_pin imports the apps package."""
    bad = [f"{m}:{line}" for m, target, line, _ in _all_imports()
           if target == "apps" or target.startswith("apps.")]
    assert not bad, bad


def test_function_local_imports_are_only_the_listed_ones():
    """A function-local import of ama_pin is in LOCAL_IMPORTS_ALLOWED (with its reason), or it
    is the CLI discovering its subcommands."""
    bad = []
    for module, target, line, local in _all_imports():
        if not (local and target.startswith("ama_pin")):
            continue
        key = (module, _resolve(target))
        if key not in LOCAL_IMPORTS_ALLOWED:
            bad.append(f"{module}:{line} imports {key[1]} inside a function")
    assert not bad, "\n".join(bad)


def test_optional_dependencies_are_imported_lazily():
    """meshcat, python-can and the other optional dependencies are never imported at module
    level of the library (the library imports without them)."""
    bad = [f"{m}:{line} imports {t}" for m, t, line, local in _all_imports()
           if t.split(".")[0] in OPTIONAL_DEPENDENCIES and not local]
    assert not bad, "\n".join(bad)


def _declared_all(init: Path) -> list[str] | None:
    """The literal ``__all__`` of a module (None when it has none)."""
    tree = ast.parse(init.read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__"
                                                for t in node.targets):
            return list(ast.literal_eval(node.value))
    return None


PACKAGES = sorted(str(p.parent.relative_to(PACKAGE)) for p in PACKAGE.rglob("__init__.py")
                  if p.parent != PACKAGE and p.parent.name != "data")


@pytest.mark.parametrize("package", PACKAGES)
def test_every_package_exports_its_public_modules(package):
    """Every package's ``__all__`` is its public API: exactly its modules and subpackages whose
    names do not start with ``_`` (``cli`` exports its entry points: names it defines)."""
    folder = PACKAGE / package
    declared = _declared_all(folder / "__init__.py")
    assert declared is not None, f"ama_pin/{package}/__init__.py has no __all__"
    if package == "cli":
        tree = ast.parse((folder / "__init__.py").read_text(encoding="utf-8"))
        defined = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
        assert set(declared) <= defined, sorted(set(declared) - defined)
        return
    public = {p.stem for p in folder.glob("*.py") if not p.stem.startswith("_")} - {"__init__"}
    public |= {p.name for p in folder.iterdir() if (p / "__init__.py").is_file()}
    assert sorted(declared) == sorted(public), (sorted(public - set(declared)),
                                                sorted(set(declared) - public))


def test_architecture_page_lists_every_module():
    """docs/architecture.md names every module of the library (regenerate it with
    ``python -m apps.architecture_doc`` when a module is added)."""
    page = (PACKAGE.parent / "docs" / "architecture.md").read_text(encoding="utf-8")
    missing = [str(p.relative_to(PACKAGE)) for p in sorted(PACKAGE.rglob("*.py"))
               if not (p.name == "__init__.py" and p.parent != PACKAGE)
               and f"`{p.relative_to(PACKAGE)}`" not in page]
    assert not missing, missing
