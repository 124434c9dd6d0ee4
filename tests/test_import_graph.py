"""The package's parts (its subpackages and top-level modules) import one another in one direction only:
every import counts, at module level and inside functions. On a cycle the test prints it, with the import
lines that close it."""

import ast
from collections import defaultdict
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "conex_jsb"


def _module_name(path: Path) -> tuple[list[str], bool]:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        return parts[:-1], True
    return parts, False


def _part(dotted: str) -> str | None:
    """The part of the package a module belongs to: ``conex_jsb.sim.run`` -> ``sim``; the package's own
    ``__init__`` (e.g. ``from conex_jsb import __version__``) -> ``__init__``."""
    parts = dotted.split(".")
    if parts[0] != PACKAGE.name:
        return None
    if len(parts) == 1:
        return "__init__"
    head = parts[1]
    if (PACKAGE / head).is_dir() or (PACKAGE / f"{head}.py").is_file():
        return head
    return "__init__"                      # a name of the package's __init__


def import_edges() -> dict[str, dict[str, list[str]]]:
    """part -> imported part -> ['module:line', ...] for every import statement of every module."""
    edges: dict[str, dict[str, list[str]]] = defaultdict(lambda: defaultdict(list))
    for path in sorted(PACKAGE.rglob("*.py")):
        mod, is_pkg = _module_name(path)
        src = _part(".".join(mod))
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = mod if is_pkg else mod[:-1]
                    base = ".".join(base[:len(base) - (node.level - 1)])
                    targets = ([f"{base}.{node.module}"] if node.module
                               else [f"{base}.{a.name}" for a in node.names])
                else:
                    targets = [node.module or ""]
            else:
                continue
            for target in targets:
                dst = _part(target)
                if dst is not None and dst != src:
                    edges[src][dst].append(f"{'.'.join(mod)}:{node.lineno}")
    return edges


def find_cycle(edges) -> list[str] | None:
    """One cycle of the graph as [a, b, ..., a], or None (depth-first search)."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node):
        state[node] = 1
        stack.append(node)
        for nxt in sorted(edges.get(node, {})):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(edges):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_the_graph_sees_function_level_imports():
    """The parser finds imports inside functions (the CLI registers its subcommands on use), so it can fail."""
    edges = import_edges()
    assert "host" in edges["cli"] and any(".cli:" in w for w in edges["cli"]["host"])
    assert find_cycle({"a": {"b": ["x:1"]}, "b": {"a": ["y:2"]}}) == ["a", "b", "a"]


def test_no_import_cycle_between_the_parts_of_the_package():
    edges = import_edges()
    cycle = find_cycle(edges)
    if cycle:
        hops = [f"  {a} -> {b}: {', '.join(edges[a][b][:3])}" for a, b in zip(cycle, cycle[1:])]
        raise AssertionError("import cycle " + " -> ".join(cycle) + "\n" + "\n".join(hops))
