"""The layers: data flows models -> engine -> controllers / learning -> viz -> app, and
nothing downstream is imported upstream (docs/design.md, "Layers"). An AST walk over every
import statement, function-local ones included, so a back-up import fails here."""

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]

# package (as a path prefix) -> top-level modules it may not import
FORBIDDEN = {
    "mjx_compose": ("controllers", "learning", "viz", "mjx_compose.app"),
    "controllers": ("learning", "viz", "mjx_compose.app"),
    "learning": ("controllers", "viz", "mjx_compose.app"),
    "viz": ("controllers", "mjx_compose.app"),
}


def _layer(path: pathlib.Path) -> str | None:
    parts = path.relative_to(ROOT).parts
    if parts[:2] == ("mjx_compose", "app"):
        return None  # the app may import everything
    return parts[0] if parts[0] in FORBIDDEN else None


def imported_modules(source: str) -> list[tuple[int, str]]:
    """(line, module) of every import in `source`, relative imports excluded."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module))
            found += [(node.lineno, f"{node.module}.{alias.name}") for alias in node.names]
    return found


def layer_violations(path: pathlib.Path, source: str | None = None) -> list[str]:
    layer = _layer(path)
    if layer is None:
        return []
    source = path.read_text() if source is None else source
    return [f"{path.relative_to(ROOT)}:{line} imports {module}"
            for line, module in imported_modules(source)
            for banned in FORBIDDEN[layer]
            if module == banned or module.startswith(banned + ".")]


def _sources():
    return sorted(p for layer in FORBIDDEN for p in (ROOT / layer).rglob("*.py"))


def test_no_layer_imports_downstream():
    violations = [v for path in _sources() for v in layer_violations(path)]
    assert violations == []


@pytest.mark.parametrize("line", ["from controllers import make_controller",
                                  "    from learning.precondition import load",
                                  "import viz.run_view",
                                  "from mjx_compose.app import scenarios"])
def test_a_back_up_import_in_the_engine_is_caught(line):
    engine_file = ROOT / "mjx_compose" / "supervisor" / "host.py"
    source = engine_file.read_text() + f"\ndef _late():\n{line if line.startswith(' ') else '    ' + line}\n"
    assert len(layer_violations(engine_file, source)) >= 1


def test_the_app_may_import_every_layer():
    cli = ROOT / "mjx_compose" / "app" / "cli.py"
    assert layer_violations(cli, "from controllers import make_controller\n") == []


def test_a_dataset_records_only_its_own_controllers_code():
    from mjx_compose.program_cache import module_closure

    balance = module_closure("controllers.balance")
    assert "controllers.balance" in balance and "controllers.poses" in balance
    assert not {"controllers.fall", "controllers.registry", "controllers.crouch_to_stand"} & set(balance)
    assert "controllers.prone_to_kneel" in module_closure("controllers.fall")  # it imports it
