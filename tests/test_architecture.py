"""The house rules that keep the code readable: one concept per module (at most 400 lines)
and layers that hold (dynamics ← planner ← studies; only the CLI reaches studies, lazily)."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("dynamics", "planner", "studies")
SHORT = (*PACKAGES, "benchmarks", "tests")
"""Folders whose every module keeps to :data:`MAX_LINES`."""
MAX_LINES = 400


def _modules(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


def _imports(path: Path, top_level_only: bool) -> set[str]:
    """The packages ``path`` imports from (absolute imports), at module level only if asked."""
    tree = ast.parse(path.read_text(), filename=str(path))
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    found = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            found |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module.split(".")[0])
    return found


@pytest.mark.parametrize("package", SHORT)
def test_no_module_is_over_400_lines(package: str) -> None:
    lines = {str(p.relative_to(ROOT)): len(p.read_text().splitlines()) for p in _modules(package)}
    long = {name: n for name, n in lines.items() if n > MAX_LINES}
    assert not long, f"modules over {MAX_LINES} lines (split them by concept): {long}"


def test_dynamics_knows_nothing_of_planning_or_plots() -> None:
    offenders = {str(p.relative_to(ROOT)): sorted(_imports(p, False) & {"planner", "studies", "matplotlib"})
                 for p in _modules("dynamics")}
    assert not {k: v for k, v in offenders.items() if v}


def test_only_the_cli_reaches_studies_and_only_lazily() -> None:
    for path in _modules("planner"):
        if path.parent.name == "cli":
            assert "studies" not in _imports(path, True), f"{path.relative_to(ROOT)} imports studies at module level"
            continue
        upward = _imports(path, False) & {"studies", "matplotlib"}
        assert not upward, f"{path.relative_to(ROOT)} imports {upward}"


def test_the_rules_see_a_violation(tmp_path: Path) -> None:
    """The checks above can fail: a module importing planner lazily is seen."""
    module = tmp_path / "m.py"
    module.write_text("def f():\n    from planner.limits import LIMITS\n    return LIMITS\n")
    assert "planner" in _imports(module, False) and "planner" not in _imports(module, True)
