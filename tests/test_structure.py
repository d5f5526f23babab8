"""Layering: ``sb3_meta/common`` and ``sb3_meta/envs`` never import the algorithm or what sits above it."""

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
