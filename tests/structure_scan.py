"""The shape of the source tree, read with ``ast``: import circles, arrows back up, sizes.

``test_architecture.py`` asserts on the import graph; run this file to print the figures
(the largest files and classes, the circles, each shared option's declarations)::

    .venv/bin/python tests/structure_scan.py [ROOT]
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("epds", "skysim")
SHARED_OPTIONS = ("--network", "--drones", "--seed", "--json", "--quiet", "--out")


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def source_files(root: Path = ROOT) -> list[Path]:
    return sorted(p for package in PACKAGES for p in (root / package).rglob("*.py"))


def _absolute(node: ast.ImportFrom, importer: str, is_package: bool) -> str | None:
    if node.level == 0:
        return node.module
    base = importer.split(".")
    base = base if is_package else base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports_of(path: Path, root: Path = ROOT) -> set[str]:
    """Every module name the file imports (top level, in functions, under TYPE_CHECKING)."""
    importer = module_name(path, root)
    is_package = path.name == "__init__.py"
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            module = _absolute(node, importer, is_package)
            if module:
                names.add(module)
                names.update(f"{module}.{alias.name}" for alias in node.names)
    return names


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """File-level graph: module -> the project's modules it imports.

    A package's ``__init__`` is left out as a target when the import names a module inside
    it (``from epds.ecp import predict`` points at ``epds.ecp.predict``), so a package that
    re-exports its modules is not a circle with each of them.
    """
    files = {module_name(p, root): p for p in source_files(root)}
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        targets = set()
        for imported in imports_of(path, root):
            if imported in files:
                targets.add(imported)
        deeper = {t for t in targets if any(o.startswith(t + ".") for o in targets)}
        graph[name] = (targets - deeper) - {name}
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected groups of two or more files (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = [0]

    def visit(node: str) -> None:
        index[node] = low[node] = counter[0]
        counter[0] += 1
        stack.append(node)
        on_stack.add(node)
        for target in sorted(graph.get(node, ())):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            group = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                group.append(member)
                if member == node:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    sys.setrecursionlimit(10_000)
    for node in sorted(graph):
        if node not in index:
            visit(node)
    return sorted(found)


def folder_of(module: str) -> str:
    """The unit an arrow is counted between: a sub-package (``epds.ecp.predict`` -> ``epds.ecp``),
    or a file at the top of a package (``epds.definitions``, ``epds.cli``) on its own."""
    return ".".join(module.split(".")[:2])


def back_arrows(graph: dict[str, set[str]]) -> list[tuple[str, str]]:
    """Pairs of folders that import each other (an arrow one way runs back up)."""
    folders: dict[str, set[str]] = {}
    for source, targets in graph.items():
        for target in targets:
            a, b = folder_of(source), folder_of(target)
            if a != b:
                folders.setdefault(a, set()).add(b)
    return sorted((a, b) for a, targets in folders.items() for b in targets
                  if a < b and a in folders.get(b, set()))


def largest_files(root: Path = ROOT, most: int = 5) -> list[tuple[int, str]]:
    sized = [(len(p.read_text(encoding="utf-8").splitlines()), p.relative_to(root).as_posix())
             for p in source_files(root)]
    return sorted(sized, reverse=True)[:most]


def largest_classes(root: Path = ROOT, most: int = 5) -> list[tuple[int, str]]:
    sized = []
    for path in source_files(root):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ClassDef):
                lines = node.end_lineno - node.lineno + 1
                sized.append((lines, f"{path.relative_to(root).as_posix()}:{node.name}"))
    return sorted(sized, reverse=True)[:most]


def option_declarations(root: Path = ROOT) -> dict[str, list[str]]:
    """Where each shared option is declared: ``add_argument("--x", ...)`` calls, by file."""
    found: dict[str, list[str]] = {option: [] for option in SHARED_OPTIONS}
    for path in source_files(root):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                    and node.func.attr == "add_argument"):
                for arg in node.args:
                    if isinstance(arg, ast.Constant) and arg.value in found:
                        found[arg.value].append(f"{path.relative_to(root).as_posix()}:{node.lineno}")
    return found


def _spec_dicts(tree: ast.AST) -> list[tuple[int, set[str]]]:
    """Dict literals whose values are mostly ``Field(...)`` calls: a configuration's checks."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict) and node.keys and all(
                isinstance(k, ast.Constant) and isinstance(k.value, str) for k in node.keys):
            calls = sum(isinstance(v, ast.Call) and getattr(v.func, "id", getattr(v.func, "attr", "")) == "Field"
                        for v in node.values)
            if calls and calls >= len(node.values) / 2:
                found.append((node.lineno, {k.value for k in node.keys}))
    return found


def configurations_declared_twice(root: Path = ROOT) -> list[str]:
    """Spec dicts whose names a class of the same file declares again as its fields (half the
    names or more, two at least): a configuration written twice."""
    found = []
    for path in source_files(root):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        classes = [(node.name, {s.target.id for s in node.body
                                if isinstance(s, ast.AnnAssign) and isinstance(s.target, ast.Name)})
                   for node in ast.walk(tree) if isinstance(node, ast.ClassDef)]
        for line, keys in _spec_dicts(tree):
            for name, fields in classes:
                shared = keys & fields
                if len(shared) >= 2 and len(shared) >= len(keys) / 2:
                    found.append(f"{path.relative_to(root).as_posix()}:{line} ~ {name} ({len(shared)} names)")
    return found


def main(root: Path = ROOT) -> None:
    graph = import_graph(root)
    print(f"{len(source_files(root))} files, "
          f"{sum(len(p.read_text(encoding='utf-8').splitlines()) for p in source_files(root))} lines")
    print("largest files:")
    for lines, name in largest_files(root):
        print(f"  {lines:5d}  {name}")
    print("largest classes:")
    for lines, name in largest_classes(root):
        print(f"  {lines:5d}  {name}")
    found = circles(graph)
    print(f"import circles between files: {len(found)}")
    for group in found:
        print("  " + " <-> ".join(group))
    arrows = back_arrows(graph)
    print(f"folders importing each other: {len(arrows)}")
    for a, b in arrows:
        print(f"  {a} <-> {b}")
    twice = configurations_declared_twice(root)
    print(f"configurations declared twice (a spec dict and a class with its names): {len(twice)}")
    for place in twice:
        print(f"  {place}")
    print("shared option declarations:")
    for option, places in option_declarations(root).items():
        print(f"  {option:10s} {len(places):3d}  {' '.join(sorted({p.split(':')[0] for p in places}))}")
    readme = root / "README.md"
    print(f"README.md: {len(readme.read_text(encoding='utf-8').splitlines())} lines")


if __name__ == "__main__":
    main(Path(sys.argv[1]).resolve() if len(sys.argv) > 1 else ROOT)
