"""Layering: every module imports only from its own layer or lower ones, and the experiments modules form no circle."""

import ast
import pathlib

import pytest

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
LAYERS = ("utils", "envs", "common", "samplers", "maml", "evaluation", "experiments", "cli")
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


def test_the_experiments_modules_import_one_another_without_a_circle():
    folder = PACKAGE / "experiments"
    modules = {_module_name(path) for path in folder.glob("*.py")} - {"sb3_meta.experiments"}
    imports = {_module_name(path): imported_modules(path) & modules for path in folder.glob("*.py")}
    done: set[str] = set()

    def visit(module: str, path: tuple[str, ...]) -> None:
        assert module not in path, " -> ".join((*path, module))
        if module not in done:
            for imported in imports.get(module, set()):
                visit(imported, (*path, module))
            done.add(module)

    for module in modules:
        visit(module, ())
