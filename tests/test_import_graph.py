"""The package's parts (its subpackages and top-level modules) import one another in one direction only, and
so do the modules inside each part: every import counts, at module level and inside functions (a function-level
import hides a cycle from Python, not from this test). A module's ``if __name__ == "__main__":`` block is its
command-line entry point, run as another module, and does not count. On a cycle the test prints it, with the
import lines that close it."""

import ast
import functools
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


def _module(dotted: str, modules: set[str]) -> str | None:
    """The package's module an import names: ``conex_jsb.control.ach.SPEC`` -> ``conex_jsb.control.ach``."""
    while dotted and dotted not in modules:
        dotted = dotted.rpartition(".")[0]
    return dotted or None


def _without_entry_point(tree: ast.Module) -> ast.Module:
    tree.body = [n for n in tree.body if not (isinstance(n, ast.If) and "__main__" in ast.unparse(n.test))]
    return tree


@functools.lru_cache(maxsize=None)
def import_edges(modules: bool = False) -> dict[str, dict[str, list[str]]]:
    """part -> imported part -> ['module:line', ...] for every import statement of every module; ``modules``:
    module -> imported module of the package (a module's import of its own package's ``__init__`` left out:
    Python runs that first anyway)."""
    edges: dict[str, dict[str, list[str]]] = defaultdict(lambda: defaultdict(list))
    paths = sorted(PACKAGE.rglob("*.py"))
    names = {".".join(_module_name(p)[0]) for p in paths}
    for path in paths:
        mod, is_pkg = _module_name(path)
        here = ".".join(mod)
        src = here if modules else _part(here)
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(_without_entry_point(tree) if modules else tree):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = mod if is_pkg else mod[:-1]
                    base = ".".join(base[:len(base) - (node.level - 1)])
                    head = f"{base}.{node.module}" if node.module else base
                else:
                    head = node.module or ""
                targets = [f"{head}.{a.name}" for a in node.names] if modules else (
                    [head] if node.module else [f"{head}.{a.name}" for a in node.names])
            else:
                continue
            for target in targets:
                dst = _module(target, names) if modules else _part(target)
                if modules and dst is not None and here.startswith(dst + "."):
                    continue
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


def _assert_no_cycle(edges) -> None:
    cycle = find_cycle(edges)
    if cycle:
        hops = [f"  {a} -> {b}: {', '.join(edges[a][b][:3])}" for a, b in zip(cycle, cycle[1:])]
        raise AssertionError("import cycle " + " -> ".join(cycle) + "\n" + "\n".join(hops))


def test_no_import_cycle_between_the_parts_of_the_package():
    _assert_no_cycle(import_edges())


def test_the_module_graph_resolves_names_to_modules():
    """``from .ach import SPEC`` points at the module ach, ``from . import registry`` at registry; a module's
    import of its own package is left out, and a function-level import counts."""
    edges = import_edges(modules=True)
    assert "conex_jsb.sim.stages" in edges["conex_jsb.control.ach"]
    assert "conex_jsb.control.ach" in edges["conex_jsb.control.design"]
    assert "conex_jsb.host" not in edges["conex_jsb.host.flight"]
    assert "conex_jsb.host.coupling" in edges["conex_jsb.host.flight"]    # imported inside fly_with_load


def test_no_import_cycle_between_the_modules_of_the_package():
    _assert_no_cycle(import_edges(modules=True))


# The layers of the package (the project's layout: configuration -> model -> simulation -> outputs), bottom up.
# A module imports modules of its own layer or below; every part's command-line modules (``cli.py``,
# ``*_cli.py``) and cliutil.py are the top layer, whatever part holds them.
LAYERS = (
    ("__init__", "units", "frames", "schema", "errors", "numfmt", "kernel_cache", "channels"),
    ("config", "runfile", "outfile", "htmlpage"),
    ("load",),
    ("sim", "effects"),
    ("analysis", "control"),
    ("host", "telemetry", "validation", "study", "clearance", "docblocks"),
    ("cli", "cliutil"),
)
LAYER_OF = {part: i for i, parts in enumerate(LAYERS) for part in parts}
CLI_LAYER = len(LAYERS) - 1


def layer(module: str) -> int:
    name = module.rpartition(".")[2]
    if name in ("cli", "cliutil") or name.endswith("_cli"):
        return CLI_LAYER
    return LAYER_OF[_part(module)]


def test_every_part_has_a_layer():
    parts = {_part(".".join(_module_name(p)[0])) for p in PACKAGE.rglob("*.py")}
    assert parts <= set(LAYER_OF), f"parts without a layer: {sorted(parts - set(LAYER_OF))}"


def test_modules_import_only_their_layer_or_below():
    edges = import_edges(modules=True)
    upward = [f"  {a} (layer {layer(a)}) -> {b} (layer {layer(b)}): {', '.join(where[:3])}"
              for a, targets in sorted(edges.items()) for b, where in sorted(targets.items()) if layer(b) > layer(a)]
    assert not upward, "imports against the layers:\n" + "\n".join(upward)
