"""The layers point one way: checked on the import statements of the source (lazy imports included)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
PACKAGES = ("agent", "schemas", "simulator_node", "change_detector")

#: The library: what it may never import.
LIBRARY = ("agent.models", "agent.search", "agent.envs", "agent.worlds", "agent.pamcts", "agent.planner",
           "agent.policies", "agent.alpha", "agent.online", "agent.estimation", "agent.errors", "agent.seeding")
ABOVE_LIBRARY = ("schemas", "agent.nodes", "simulator_node", "change_detector", "agent.experiments", "agent.cli")


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            out[name.removesuffix(".__init__")] = path
    return out


MODULES = _modules()


def _resolve(name: str) -> str | None:
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imports(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {t for a in node.names if (t := _resolve(a.name))}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for a in node.names:
                full = f"{node.module}.{a.name}"
                t = _resolve(full) if full in MODULES else _resolve(node.module)
                if t:
                    found.add(t)
    return found


GRAPH = {m: _imports(p) - {m} for m, p in MODULES.items()}


def _under(module: str, prefixes: tuple[str, ...]) -> bool:
    return any(module == p or module.startswith(p + ".") for p in prefixes)


def _package(module: str) -> str:
    parts = module.split(".")
    return ".".join(parts[:2]) if parts[0] == "agent" else parts[0]


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` (depth-first search), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                return stack[stack.index(m):] + [m]
            if m not in state and (found := visit(m)):
                return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (found := visit(n)):
            return found
    return None


def test_the_library_imports_no_wire_contract_node_or_experiment() -> None:
    bad = [(m, t) for m, ts in GRAPH.items() if _under(m, LIBRARY) for t in ts if _under(t, ABOVE_LIBRARY)]
    assert bad == []


def test_the_wire_contract_imports_nothing_of_the_project_but_itself() -> None:
    bad = [(m, t) for m, ts in GRAPH.items() if _under(m, ("schemas",)) for t in ts if not _under(t, ("schemas",))]
    assert bad == []


def test_no_import_cycle_between_modules() -> None:
    graph = {m: {t for t in ts if not t.endswith("__init__")} for m, ts in GRAPH.items()}
    # a package's __init__ re-exporting its own modules is not a cycle between modules
    graph = {m: {t for t in ts if not m.startswith(t + ".")} for m, ts in graph.items()}
    assert _cycle(graph) is None


def test_no_import_cycle_between_packages() -> None:
    """Packages: ``agent``'s sub-packages and modules, and the other top-level folders."""
    graph: dict[str, set[str]] = {}
    for m, ts in GRAPH.items():
        graph.setdefault(_package(m), set()).update(_package(t) for t in ts if _package(t) != _package(m))
    graph.get("agent", set()).clear()  # agent/__init__.py is the public API: it re-exports the library
    assert _cycle(graph) is None


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def _readme_layers() -> list[list[str]]:
    """The module prefixes of each row of the README's layer table, in the table's order."""
    import re

    text = (ROOT / "README.md").read_text()
    table = text[text.index("| layer | where | what |"):].split("\n\n")[0].splitlines()[2:]
    rows = []
    for line in table:
        where = line.split("|")[2]
        paths = re.findall(r"`([^`]+)`", where)
        rows.append([p.removesuffix("/").removesuffix(".py").removesuffix("/__init__").replace("/", ".")
                     for p in paths])
    return rows


def _row(module: str, rows: list[list[str]]) -> int | None:
    """The README row a module belongs to (the longest prefix that names it), or None."""
    best, length = None, -1
    for i, prefixes in enumerate(rows):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > length:
                best, length = i, len(p)
    return best


def test_the_readme_lists_the_layers_in_their_dependency_order() -> None:
    # Every module is in a row, and imports only from its own row or the rows above it.
    rows = _readme_layers()
    assert len(rows) >= 10 and all(rows)
    unplaced = sorted(m for m in MODULES if _row(m, rows) is None)
    assert unplaced == []
    upward = sorted((m, t) for m, ts in GRAPH.items() for t in ts if _row(t, rows) > _row(m, rows))
    assert upward == []


def test_the_layer_order_check_sees_an_upward_import() -> None:
    rows = [["agent.models"], ["agent.search"]]
    assert _row("agent.search.dp", rows) == 1 and _row("agent.models.base", rows) == 0
    assert _row("agent.models.base", [["agent"], ["agent.models"]]) == 1  # the longest prefix
