"""The layout: every import between the package's modules goes down a fixed order of
layers, so that there is no import cycle, and the picture of it in docs/architecture.md
is the one the code has (rerun with LAMMPS_HEAP_UPDATE_GRAPH=1 after an intended change).
"""

from __future__ import annotations

import ast
import os
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "lammps_heap"
ARCHITECTURE = ROOT / "docs" / "architecture.md"
BEGIN, END = "<!-- import graph: begin -->", "<!-- import graph: end -->"

# Lower layers first; a module may import only from its own component or a lower layer.
# The first FOUNDATIONS layers are the foundations: everything may use them.
LAYERS = (
    ("errors", "_version", "_children", "_interrupt"),
    ("_mpi",),  # MPI launching uses _children's parent-death signal
    ("config", "outputs"),
    ("deck", "session"),
    ("rundir",),
    ("analysis",),
    ("engine",),
    ("plots",),
    ("sweep", "crosscheck"),
    ("api",),
    ("cli", "__init__"),
    ("__main__",),
)
LAYER = {component: k for k, names in enumerate(LAYERS) for component in names}
FOUNDATIONS = 2


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def imports_of(path: Path) -> set[str]:
    """The package's modules that ``path`` imports at run time, at module level or inside
    a function (imports under ``if TYPE_CHECKING`` are for the type checker only)."""
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _type_checking(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("lammps_heap"))
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("lammps_heap"):
            base = node.module or ""
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                found.add(sub if sub in MODULES else base)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(path.read_text()))
    return found


def component(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def module_graph() -> dict[str, set[str]]:
    return {name: imports_of(path) - {name} for name, path in MODULES.items()}


def component_graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = defaultdict(set)
    for module, targets in module_graph().items():
        graph[component(module)].update(component(t) for t in targets)
    return {c: targets - {c} for c, targets in graph.items()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` (a list of nodes, first = last), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def walk(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*stack[stack.index(nxt) :], nxt]
            if nxt not in state:
                cycle = walk(nxt)
                if cycle:
                    return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            cycle = walk(node)
            if cycle:
                return cycle
    return None


def mermaid() -> str:
    """The component graph as a Mermaid flowchart, layer by layer (top: the entry points).
    Imports of the foundations (errors, _version, _children, _interrupt, _mpi: everything
    may use them) are left out of the picture, not out of the checks."""
    graph = {
        source: {t for t in targets if LAYER[t] >= FOUNDATIONS}
        for source, targets in component_graph().items()
        if LAYER[source] >= FOUNDATIONS
    }
    lines = ["```mermaid", "flowchart TD"]
    for k in reversed(range(FOUNDATIONS, len(LAYERS))):
        names = [n for n in LAYERS[k] if n in graph]
        if names:
            lines.append(f'    subgraph layer{k - FOUNDATIONS + 1} [" "]')
            lines += [f"        {n.strip('_') or n}[{n}]" for n in names]
            lines.append("    end")
    for source in sorted(graph, key=lambda c: (-LAYER[c], c)):
        for target in sorted(graph[source], key=lambda c: (-LAYER[c], c)):
            lines.append(f"    {source.strip('_')} --> {target.strip('_')}")
    lines.append("```")
    return "\n".join(lines) + "\n"


def test_the_module_graph_has_no_cycle():
    assert find_cycle(module_graph()) is None


def test_the_component_graph_has_no_cycle():
    assert find_cycle(component_graph()) is None


def test_a_cycle_would_be_found():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_every_import_goes_down_the_layers():
    assert set(component_graph()) <= set(LAYER), "a component with no layer"
    upward = [
        f"{module} imports {target}"
        for module, targets in module_graph().items()
        for target in targets
        if component(target) != component(module)
        and LAYER[component(target)] >= LAYER[component(module)]
    ]
    assert upward == []


def test_the_plots_do_not_know_the_sweep_and_the_engine_does_not_draw():
    graph = component_graph()
    assert "sweep" not in graph["plots"] and "plots" not in graph["engine"]
    assert "engine" not in graph["analysis"]


def test_the_picture_in_the_docs_is_the_code():
    text = ARCHITECTURE.read_text()
    start, end = text.index(BEGIN) + len(BEGIN), text.index(END)
    if os.environ.get("LAMMPS_HEAP_UPDATE_GRAPH"):
        ARCHITECTURE.write_text(text[:start] + "\n" + mermaid() + text[end:])
        pytest.skip("docs/architecture.md rewritten")
    assert text[start:end].strip() == mermaid().strip()
