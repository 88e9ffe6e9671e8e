"""Which way imports point (ARCHITECTURE.md), checked on the source with ``ast``.

Every ``import`` and ``from ... import`` counts, at the top of a module, inside a function or
under ``TYPE_CHECKING``. No file imports its own importer, directly or round a circle, and no
two folders import each other (the file graph of ``structure_scan.py``).
"""

from __future__ import annotations

import ast
from pathlib import Path

from structure_scan import back_arrows, circles, configurations_declared_twice, import_graph

ROOT = Path(__file__).resolve().parents[1]
SCHEDULER = ("epds.simulation", "epds.composition")


def imported_modules(path: Path) -> set[str]:
    """Every module the file imports, by absolute name."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def modules_under(folder: str) -> list[Path]:
    return sorted((ROOT / folder).rglob("*.py"))


def offenders(folder: str, forbidden: tuple[str, ...], allowed_in: str | None = None) -> dict[str, list[str]]:
    found = {}
    for path in modules_under(folder):
        relative = path.relative_to(ROOT).as_posix()
        if allowed_in is not None and relative.startswith(allowed_in):
            continue
        bad = sorted(m for m in imported_modules(path) if m.split(".")[0] in forbidden or m.startswith(forbidden))
        if bad:
            found[relative] = bad
    return found


def test_only_the_operation_wing_imports_the_scheduler():
    assert offenders("skysim", SCHEDULER, allowed_in="skysim/operation/") == {}


def test_the_foundation_imports_neither_pybullet_nor_torch_nor_the_rest_of_the_project():
    assert offenders("epds/core", ("pybullet", "torch", "skysim")) == {}
    for path in modules_under("epds/core"):
        project = {m for m in imported_modules(path) if m.startswith("epds.")}
        assert all(m.startswith("epds.core") for m in project), f"{path.name} imports {sorted(project)}"


def test_the_planner_knows_nothing_of_pybullet_or_the_simulator():
    assert offenders("epds", ("pybullet", "skysim")) == {}


def test_only_the_world_wing_touches_bullet():
    assert offenders("skysim", ("pybullet",), allowed_in="skysim/world/") == {}
    users = {p.relative_to(ROOT).as_posix() for p in modules_under("skysim")
             if "skysim.world.bullet" in imported_modules(p)}
    assert users and all(u.startswith("skysim/world/") for u in users)


def test_the_checker_sees_imports_inside_functions(tmp_path):
    """The checks above would pass vacuously if function-level imports were missed."""
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from epds.simulation import simulate\n    import pybullet\n")
    assert {"epds.simulation", "epds.simulation.simulate", "pybullet"} <= imported_modules(probe)
    assert len(modules_under("skysim")) > 20 and len(modules_under("epds")) > 20


def test_no_file_imports_its_own_importer():
    found = circles(import_graph(ROOT))
    assert found == [], "import circles: " + "; ".join(" <-> ".join(group) for group in found)


def test_no_two_folders_import_each_other():
    found = back_arrows(import_graph(ROOT))
    assert found == [], "folders importing each other: " + "; ".join(f"{a} <-> {b}" for a, b in found)


def test_the_checker_sees_a_circle_it_is_given(tmp_path):
    """The two rules above would pass vacuously if the graph missed a circle: here ``a`` imports
    ``b`` inside a function and ``b`` imports ``a`` relatively, and two folders import each other
    through different files."""
    package = tmp_path / "epds"
    for folder in (package / "x", package / "y"):
        folder.mkdir(parents=True)
        (folder / "__init__.py").write_text("")
    (package / "__init__.py").write_text("")
    (package / "a.py").write_text("def f():\n    from epds import b\n")
    (package / "b.py").write_text("from .a import f\n")
    (package / "x" / "first.py").write_text("from epds.y.second import g\n")
    (package / "x" / "third.py").write_text("")
    (package / "y" / "second.py").write_text("g = 1\n")
    (package / "y" / "fourth.py").write_text("from epds.x import third\n")
    graph = import_graph(tmp_path)
    assert circles(graph) == [["epds.a", "epds.b"]]
    assert back_arrows(graph) == [("epds.a", "epds.b"), ("epds.x", "epds.y")]
    assert len(import_graph(ROOT)) > 100


def test_no_configuration_is_declared_twice():
    """A configuration's fields are named once: the dataclass's ``setting`` fields carry their
    checks (``epds.core.config``), never a spec dict beside a class with the same names."""
    assert configurations_declared_twice(ROOT) == []


def test_the_checker_sees_a_configuration_declared_twice(tmp_path):
    package = tmp_path / "epds"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "twice.py").write_text(
        "_SPEC = {'speed': Field(float), 'mass': Field(float), 'name': Field(str)}\n"
        "class Settings:\n    speed: float\n    mass: float\n")
    (package / "once.py").write_text(
        "class Settings:\n    speed: float = setting(float)\n    mass: float = setting(float)\n")
    assert configurations_declared_twice(tmp_path) == ["epds/twice.py:1 ~ Settings (2 names)"]
