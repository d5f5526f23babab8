"""Layering: every module imports only from its own layer or lower ones, and the package's import graph has no circle;
every callback the package defines is importable from ``sb3_meta``."""

import ast
import pathlib

import pytest
from stable_baselines3.common.callbacks import BaseCallback

import sb3_meta

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / "sb3_meta"
ABOVE = ("sb3_meta.maml", "sb3_meta.evaluation", "sb3_meta.experiments", "sb3_meta.cli")


def imported_modules(path: pathlib.Path) -> set[str]:
    modules = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            modules.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            modules.add(node.module)
    return modules


@pytest.mark.parametrize("layer", ["common", "envs"])
def test_lower_layers_do_not_import_the_algorithm(layer):
    offenders = {
        f"{path.relative_to(PACKAGE)}: {module}"
        for path in (PACKAGE / layer).rglob("*.py")
        for module in imported_modules(path)
        if module.startswith(ABOVE)
    }
    assert not offenders


#: the package's layers, bottom to top: a module imports only from its own layer or lower ones
LAYERS = ("utils", "envs", "common", "samplers", "maml", "reptile", "evaluation", "experiments", "cli")
#: modules at a layer other than their folder's name
LAYER_OF = {"presets": "maml"}


def _layer(module: str) -> int | None:
    parts = module.split(".")
    if parts[0] != "sb3_meta" or len(parts) < 2:
        return None
    name = LAYER_OF.get(parts[1], parts[1])
    return LAYERS.index(name) if name in LAYERS else None


def _module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def test_every_module_imports_only_its_layer_or_lower():
    offenders = set()
    for path in PACKAGE.rglob("*.py"):
        own = _layer(_module_name(path))
        for module in imported_modules(path):
            layer = _layer(module)
            if own is not None and layer is not None and layer > own:
                offenders.add(f"{path.relative_to(PACKAGE)}: {module}")
    assert not offenders


def test_the_package_import_graph_has_no_circle():
    """Built from the source, function-level imports included: no module imports itself through others (an
    import inside a function to dodge a circle would show here). The optional heavy dependencies that modules
    import lazily (ray, mujoco, yaml) are outside the package and not part of the graph."""
    paths = {_module_name(path): path for path in PACKAGE.rglob("*.py")}
    imports = {name: {m for m in imported_modules(path) if m in paths and m != name} for name, path in paths.items()}
    # Importing a package runs its __init__, which imports the modules it re-exports: an edge into a package
    # stands for edges into all of those (a module's own package's __init__ is not run by importing the module).
    packages = {name for name, path in paths.items() if path.name == "__init__.py"}

    def targets(module: str) -> set[str]:
        found: set[str] = set()
        for imported in imports[module]:
            if imported in packages and not module.startswith(f"{imported}."):
                found |= {m for m in _reexported(imported) if m != module}
            elif imported not in packages:
                found.add(imported)
        return found

    def _reexported(package: str) -> set[str]:
        out: set[str] = set()
        for imported in imports[package]:
            out |= _reexported(imported) if imported in packages else {imported}
        return out

    done: set[str] = set()

    def visit(module: str, chain: tuple[str, ...]) -> None:
        assert module not in chain, " -> ".join((*chain, module))
        if module not in done:
            for imported in targets(module):
                visit(imported, (*chain, module))
            done.add(module)

    for module in sorted(set(paths) - packages):
        visit(module, ())
    assert len(done) > 60  # the graph really is the package's


def _callback_classes() -> set[str]:
    """:return: the public classes of the package's source that derive from a callback class (found by their bases'
    names, so that no optional dependency needs importing)"""
    return {
        node.name
        for path in PACKAGE.rglob("*.py")
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, ast.ClassDef)
        and not node.name.startswith("_")
        and any(ast.unparse(base).endswith("Callback") for base in node.bases)
    }


def test_every_callback_is_exported_from_the_top_level_package():
    names = _callback_classes()
    assert {"MetaCheckpointCallback", "TaskLearningCurves", "AdaptiveThreads"} <= names  # the search finds them
    for name in sorted(names):
        assert name in sb3_meta.__all__, name
        exported = getattr(sb3_meta, name)
        assert issubclass(exported, BaseCallback) and exported.__name__ == name, name
