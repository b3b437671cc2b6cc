"""The package's floors, read from docs/layers.md, held against its imports.

Every import of a ``robust_ctrl`` module (at the top of a file, inside a
function, or under ``TYPE_CHECKING``) is read from the source with ``ast``;
nothing is imported. The checks are run on the package and, to show they can
fail, on small packages written here with the faults they look for.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "robust_ctrl"
LAYERS = ROOT / "docs" / "layers.md"
#: What an import that runs up the floors carries on its line or the one above.
MARK = "# layering:"
#: The target: upward imports, each commented, at most this many.
MOST_UPWARD = 2


def floors_of(text: str) -> dict[str, int]:
    """Each wing (a folder or a top-level module) by floor, from the table."""
    floors: dict[str, int] = {}
    for line in text.splitlines():
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if len(cells) < 2 or not cells[0].isdigit():
            continue
        for wing in re.findall(r"`([A-Za-z_][A-Za-z0-9_]*)`", cells[1]):
            floors[wing] = int(cells[0])
    return floors


def module_name(path: Path, package: Path) -> str:
    parts = list(path.relative_to(package.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path, package: Path) -> list[tuple[str, int, str]]:
    """(imported module, line, source line and the one above) of every import."""
    name, source = package.name, path.read_text()
    lines = source.splitlines()
    me = module_name(path, package)
    base = me if path.name == "__init__.py" else me.rpartition(".")[0]
    modules = {module_name(p, package) for p in package.rglob("*.py")}
    found = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.Import | ast.ImportFrom):
            continue
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        else:
            parent = node.module or ""
            if node.level:
                up = base.split(".")[: len(base.split(".")) - node.level + 1]
                parent = ".".join([*up, *([node.module] if node.module else [])])
            # ``from pkg import module`` imports the module itself
            targets = [
                f"{parent}.{alias.name}"
                if f"{parent}.{alias.name}" in modules
                else parent
                for alias in node.names
            ]
        context = "\n".join(lines[max(node.lineno - 2, 0) : node.end_lineno])
        for target in targets:
            if target == name or target.startswith(name + "."):
                found.append((target, node.lineno, context))
    return found


def wing_of(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def check(package: Path, layers: str) -> dict[str, list[str]]:
    """What breaks the floors: cycles, unlisted wings, uncommented upward imports.

    Also an import of the package's top (``robust_ctrl``) from inside it, and
    a module that takes a name from its own wing's ``__init__.py``.
    """
    floors = floors_of(layers)
    problems: dict[str, list[str]] = {
        "unlisted": [],
        "upward": [],
        "uncommented": [],
        "cycles": [],
        "top": [],
        "own face": [],
    }
    graph: dict[str, set[str]] = {}
    for path in sorted(package.rglob("*.py")):
        me = module_name(path, package)
        graph.setdefault(me, set())
        wing = wing_of(me)
        if me != package.name and wing not in floors:
            problems["unlisted"].append(me)
        for target, line, context in imports_of(path, package):
            graph[me].add(target)
            where = f"{path.relative_to(package.parent)}:{line} imports {target}"
            if target == package.name and me != package.name:
                problems["top"].append(where)
            face = f"{package.name}.{wing}"
            if target == face and me != face:
                problems["own face"].append(where)
            if me == package.name or wing not in floors:
                continue
            there = floors.get(wing_of(target))
            if there is not None and there > floors[wing]:
                problems["upward"].append(where)
                if MARK not in context:
                    problems["uncommented"].append(where)
    problems["cycles"] = cycles(graph)
    return problems


def cycles(graph: dict[str, set[str]]) -> list[str]:
    """Every strongly connected set of two or more modules (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[str] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for other in graph.get(node, ()):
            if other not in graph:
                continue
            if other not in index:
                visit(other)
                low[node] = min(low[node], low[other])
            elif other in on_stack:
                low[node] = min(low[node], index[other])
        if low[node] == index[node]:
            members = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                members.append(member)
                if member == node:
                    break
            if len(members) > 1 or node in graph.get(node, ()):
                found.append(" -> ".join(sorted(members)))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_the_table_lists_every_wing_of_the_package_once():
    floors = floors_of(LAYERS.read_text())
    wings = {
        p.name if p.is_dir() else p.stem
        for p in PACKAGE.iterdir()
        if (p.is_dir() and (p / "__init__.py").exists())
        or (p.suffix == ".py" and p.name != "__init__.py")
    }
    assert set(floors) == wings
    assert sorted(set(floors.values())) == list(range(1, max(floors.values()) + 1))


def test_the_package_keeps_its_floors():
    problems = check(PACKAGE, LAYERS.read_text())
    assert problems["cycles"] == []
    assert problems["unlisted"] == []
    assert problems["uncommented"] == []
    assert problems["top"] == []
    assert problems["own face"] == []
    assert len(problems["upward"]) <= MOST_UPWARD, problems["upward"]


@pytest.fixture
def toy(tmp_path):
    """A package of three floors: base, low, high."""
    package = tmp_path / "toy"
    for folder in ("low", "high"):
        (package / folder).mkdir(parents=True)
        (package / folder / "__init__.py").write_text("")
    (package / "__init__.py").write_text("")
    (package / "base.py").write_text("")
    (package / "low" / "one.py").write_text("from toy.base import x\n")
    (package / "high" / "two.py").write_text("from toy.low.one import y\n")
    layers = "| floor | wing |\n|---|---|\n"
    layers += "| 1 | `base` |\n| 2 | `low` |\n| 3 | `high` |\n"
    return package, layers


def test_the_check_passes_a_package_that_keeps_its_floors(toy):
    package, layers = toy
    assert all(v == [] for v in check(package, layers).values())


def test_the_check_finds_an_upward_import_and_reads_its_comment(toy):
    package, layers = toy
    low = package / "low" / "one.py"
    low.write_text("def f():\n    from toy.high.two import z\n")
    problems = check(package, layers)
    assert (
        problems["upward"]
        == problems["uncommented"]
        == ["toy/low/one.py:2 imports toy.high.two"]
    )
    low.write_text(
        "def f():\n    # layering: f needs two's z, a law of the floor above\n"
        "    from toy.high.two import z\n"
    )
    problems = check(package, layers)
    assert problems["upward"] and not problems["uncommented"]


def test_the_check_finds_a_cycle_an_unlisted_wing_and_a_use_of_the_top(toy):
    package, layers = toy
    (package / "low" / "three.py").write_text("import toy.low.four\n")
    (package / "low" / "four.py").write_text("from toy.low import three\n")
    (package / "extra.py").write_text("from toy import base\nimport toy\n")
    (package / "high" / "five.py").write_text("from toy.high import two\n")
    (package / "high" / "six.py").write_text("from toy.high import y\n")
    problems = check(package, layers)
    assert problems["cycles"] == ["toy.low.four -> toy.low.three"]
    assert problems["unlisted"] == ["toy.extra"]
    assert problems["top"] == ["toy/extra.py:2 imports toy"]
    # a sibling module by its package is fine; a name from the wing's face is not
    assert problems["own face"] == ["toy/high/six.py:1 imports toy.high"]
