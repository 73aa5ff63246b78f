"""The import graph has no circles, in Python (module by module) or in Rust (top-level module by
top-level module of each crate): a layer that imports the layer that imports it cannot be read,
tested or split on its own.

Python: every ``import``/``from ... import`` in ``python/psg``, lazy ones inside functions too (a
lazy import hides a circle, it does not remove it). An import of a package counts as an import of
its ``__init__``; ``from pkg import name`` counts as an import of ``pkg.name`` when that is a module.

Rust: file by file in ``crates/*/src`` and ``firmware_sim/src``; every ``use`` and every
``crate::``/``super::`` path outside comments counts, resolved to the file that defines the item
(a ``mod.rs`` that re-exports its children is a facade: its edges to them are left out).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PY_ROOT = ROOT / "python"


def _py_modules() -> dict[str, Path]:
    mods = {}
    for path in (PY_ROOT / "psg").rglob("*.py"):
        parts = list(path.relative_to(PY_ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        mods[".".join(parts)] = path
    return mods


def _py_graph() -> dict[str, set[str]]:
    mods = _py_modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base_name = ".".join(base + ([node.module] if node.module else []))
                else:
                    base_name = node.module or ""
                targets = [
                    f"{base_name}.{a.name}" if f"{base_name}.{a.name}" in mods else base_name for a in node.names
                ]
            for t in targets:
                while t and t not in mods:  # `import a.b.c` of a name inside a module
                    t = t.rpartition(".")[0]
                if t and t != mod:
                    graph[mod].add(t)
    return graph


_COMMENT = re.compile(r"//[^\n]*|/\*.*?\*/", re.S)
_USE = re.compile(r"^\s*(?:pub(?:\([^)]*\))?\s+)?use\s+([^;]+);", re.M)
_PATH = re.compile(r"\b(?:crate|super|self)(?:::[A-Za-z_][A-Za-z0-9_]*)+")
_MOD = re.compile(r"^\s*(?:pub(?:\([^)]*\))?\s+)?mod\s+([a-z_][a-z0-9_]*)\s*;", re.M)


def _expand(tree: str) -> list[str]:
    """``a::{b, c::{d, e}}`` -> ``a::b``, ``a::c::d``, ``a::c::e`` (``as`` renames dropped)."""
    tree = re.sub(r"\s+as\s+\w+", "", re.sub(r"\s+", "", tree))
    if "{" not in tree:
        return [tree]
    head, body = tree.split("{", 1)
    if not body.endswith("}"):
        return []  # not a use tree
    body = body[:-1]
    parts, depth, cur = [], 0, ""
    for ch in body:
        depth += ch == "{"
        depth -= ch == "}"
        if ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    parts.append(cur)
    return [head + q if q != "self" else head.rstrip(":") for p in parts if p for q in _expand(p)]


def _rust_modules(src: Path) -> dict[tuple[str, ...], Path]:
    mods = {}
    for path in src.rglob("*.rs"):
        parts = list(path.relative_to(src).with_suffix("").parts)
        if parts[-1] in ("mod", "lib", "main"):
            parts.pop()
        mods[tuple(parts)] = path
    return mods


def _rust_graph(src: Path) -> dict[str, set[str]]:
    """File-level graph of one crate. ``crate::``, ``super::`` and ``self::`` paths and ``use`` trees
    are resolved to the file that defines the item, following a ``mod.rs``'s ``pub use child::Item``
    re-exports; a module's edges to its own submodules (a facade re-exporting them) are left out."""
    mods = _rust_modules(src)
    code = {m: _COMMENT.sub("", p.read_text()) for m, p in mods.items()}
    children = {m: set(_MOD.findall(c)) for m, c in code.items()}
    reexports: dict[tuple[str, ...], dict[str, tuple[str, ...]]] = {}
    for m, c in code.items():
        table = {}
        for tree in re.findall(r"^\s*pub\s+use\s+([^;]+);", c, re.M):
            for path in _expand(tree):
                segs = path.split("::")
                if segs[0] in children[m]:
                    table[segs[-1]] = (*m, *segs[:-1])
        reexports[m] = table

    def resolve(segs: list[str], here: tuple[str, ...]) -> tuple[str, ...] | None:
        if segs[0] == "crate":
            base: tuple[str, ...] = ()
        elif segs[0] in ("super", "self"):
            base = here
            while segs and segs[0] in ("super", "self"):
                base = base[:-1] if segs.pop(0) == "super" else base
            segs = ["crate", *base, *segs]
            base = ()
        elif segs[0] in children.get(here, ()):
            segs = ["crate", *here, *segs]
            base = ()
        else:
            return None
        mod = base
        for seg in segs[1:]:
            if (*mod, seg) in mods:
                mod = (*mod, seg)
                continue
            seen = set()
            while seg in reexports.get(mod, {}) and mod not in seen:  # follow `pub use child::Item`
                seen.add(mod)
                mod = reexports[mod][seg]
            break
        return mod

    graph: dict[str, set[str]] = {"::".join(m): set() for m in mods}
    for m, c in code.items():
        paths = [p for tree in _USE.findall(c) for p in _expand(tree)] + _PATH.findall(c)
        for p in paths:
            target = resolve(p.split("::"), m)
            if not target or target[: len(m)] == m:  # the crate root, itself, or its own submodules
                continue
            graph["::".join(m)].add("::".join(target))
    return graph


def _rust_graphs() -> dict[str, dict[str, set[str]]]:
    srcs = [*sorted((ROOT / "crates").glob("*/src")), ROOT / "firmware_sim" / "src"]
    return {src.parent.name: _rust_graph(src) for src in srcs}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one member (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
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
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_cycle_finder_sees_a_two_module_circle_and_nothing_in_a_chain():
    assert _cycles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [["a", "b"]]
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": set()}) == []


def test_the_graphs_see_known_edges():
    # Guards the parsers: a graph without edges would pass the circle tests vacuously.
    assert "psg.dataset.join" in _py_graph()["psg.dataset.recover"]
    assert "psg.dataset.recover" in _py_graph()["psg.dataset.recorder"]  # a lazy import counts
    assert {"source", "sources"} <= _rust_graphs()["psg_io"]["open"]
    assert "sampler::batch" in _rust_graphs()["psg_io"]["sampler::handle"]


def test_python_imports_have_no_circle():
    assert _cycles(_py_graph()) == []


def test_rust_modules_have_no_circle():
    found = {crate: c for crate, graph in _rust_graphs().items() if (c := _cycles(graph))}
    assert found == {}
