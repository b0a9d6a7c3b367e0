"""The import graph of harness/ and techniques/ points one way: no module imports, however
indirectly, a module that imports it back, and harness.scene and harness.gpu (below the
techniques) never reach a technique module. Every `import` and `from` counts, at module level
and inside functions: a function-level import is still a dependency, only a later one."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("harness", "techniques")
BELOW_TECHNIQUES = ("harness.scene", "harness.gpu", "harness.constants", "harness.layout")


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def import_graph() -> dict[str, set[str]]:
    """module -> the project modules it imports (`from a import b` is a.b where b is a module)."""
    mods = _modules()
    graph = {}
    for name, path in mods.items():
        package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        targets = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package[:len(package) - node.level + 1]
                    src = ".".join(base + ([node.module] if node.module else []))
                else:
                    src = node.module
                targets |= {f"{src}.{a.name}" if f"{src}.{a.name}" in mods else src for a in node.names}
        graph[name] = {t for t in targets if t in mods and t != name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def reachable(graph: dict[str, set[str]], start: str) -> dict[str, str]:
    """Every module `start` imports, directly or not: module -> the module that imports it."""
    via, todo = {}, [start]
    while todo:
        v = todo.pop()
        for w in graph.get(v, ()):
            if w not in via and w != start:
                via[w] = v
                todo.append(w)
    return via


def _in(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


def test_the_checks_see_a_cycle_and_the_real_graph():
    # the finder itself: a circle of three beside a chain, and a module importing a sibling of its package
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []
    graph = import_graph()
    assert "harness.config" in graph["harness.workload"]             # from harness.config import ...
    assert "harness.sweep.run_json" in graph["harness.sweep.merge"]  # from .run_json import ...
    assert "techniques" in graph["harness.render.frame_config"]     # from . import get
    assert "harness.gpu" in graph["harness.render.frame_config"]    # from harness import gpu (a package)


def chains_into(graph: dict[str, set[str]], start: str, package: str) -> list[str]:
    """"a -> b -> c" for every module of `package` that `start` reaches, by the path found."""
    via, out = reachable(graph, start), []
    for target in sorted(t for t in via if _in(t, package)):
        chain = [target]
        while chain[-1] != start:
            chain.append(via[chain[-1]])
        out.append(" -> ".join(reversed(chain)))
    return out


def test_no_module_imports_itself_back():
    found = cycles(import_graph())
    assert not found, "import cycles (move what both sides need into a module below them):\n" + \
        "\n".join(" <-> ".join(c) for c in found)


def test_scene_and_gpu_never_reach_the_techniques():
    graph = import_graph()
    bad = []
    for mod in graph:
        if not any(_in(mod, p) for p in BELOW_TECHNIQUES):
            continue
        bad += chains_into(graph, mod, "techniques")
    assert not bad, "harness.scene and harness.gpu sit below the techniques:\n" + "\n".join(bad)


def test_the_techniques_never_reach_the_renderer():
    """The renderer looks techniques up; a technique sees only what lies below both (the
    constants, the layouts, the GPU and the scene), so a plug-in never depends on the frame."""
    graph = import_graph()
    bad = []
    for mod in (m for m in graph if _in(m, "techniques")):
        bad += chains_into(graph, mod, "harness.render")
    assert not bad, "harness.render sits above the techniques:\n" + "\n".join(bad)
