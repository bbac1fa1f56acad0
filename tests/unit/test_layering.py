"""Imports point down the layers of the architecture, and no import cycle exists.

The layers, lowest first (README.md, "Layers"). A module may import a module of a lower layer, or
of its own layer in the core (1-5). Every import counts: module-level and function-level alike,
read with ``ast`` from the source files. A new top-level module must be given a layer here.

1. ``errors``, ``units``, ``params``, ``signals``, ``plain``, ``layout`` (index layouts),
   ``timing`` (the sample grid and run limits), ``metric_rules``, ``variation`` (the
   ``--vary`` rules of Monte-Carlo runs and the envs' domain randomisation): validated data, no
   physics;
   ``_numba_cache`` (where numba caches: imported first by the root, it imports no module of ours).
2. Physics: ``plant``, ``pneumatics``, ``sensors``, ``friction``, ``disturbances``, ``modal``
   (the modes of the linearised plant).
3. Control: ``controllers``, ``estimators``, ``trajectories``.
4. ``sim``: the sampled-data engine.
5. What defines and scores a run: ``scenario`` (a run as data, built on the engine),
   ``experiments`` (named scenarios), ``analysis.metrics`` (the metrics an experiment reports)
   and ``analysis.verdict`` (the condition a run ends in, part of its metrics),
   and the package root ``cartseesaw`` (it re-exports the core, up to ``scenario``).
6. Edges, in their own order, lowest first; an edge imports only the core and the edges before it,
   never a sibling of its own rank:
   ``analysis`` (figures, findings, reports) < ``io`` (files) < ``sweep`` | ``rig`` | ``envs`` |
   ``identification`` (siblings) < ``app`` (the web lab) < ``cli`` < ``__main__``.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).parents[2] / "src" / "cartseesaw"

LAYERS: dict[str, float] = {
    "_numba_cache": 1,
    "errors": 1,
    "units": 1,
    "params": 1,
    "param_fields": 1,
    "signals": 1,
    "plain": 1,
    "layout": 1,
    "timing": 1,
    "metric_rules": 1,
    "variation": 1,
    "plant": 2,
    "pneumatics": 2,
    "sensors": 2,
    "friction": 2,
    "disturbances": 2,
    "modal": 2,
    "controllers": 3,
    "estimators": 3,
    "trajectories": 3,
    "sim": 4,
    "scenario": 5,
    "experiments": 5,
    "analysis.metrics": 5,
    "analysis.verdict": 5,
    "analysis.windows": 5,
    "": 5,  # the package root, cartseesaw/__init__.py
    "analysis": 6.0,
    "io": 6.1,
    "sweep": 6.2,
    "rig": 6.2,
    "identification": 6.2,
    "envs": 6.2,
    "app": 6.3,
    "cli": 6.4,
    "__main__": 6.5,
}
"""Layer of each top-level module or package (a dotted entry overrides its package's)."""
CORE_TOP = 5
"""Layers up to here may import within their own layer; edges may not (siblings stay apart)."""

KNOWN: set[tuple[str, str]] = set()
"""Import edges that still break a rule, each to be removed, never to be added to."""


def module_name(path: Path) -> str:
    """``cartseesaw.x.y`` -> ``x.y`` ('' for the package root)."""
    parts = path.relative_to(PACKAGE).with_suffix("").parts
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def modules() -> dict[str, Path]:
    """Every module of the package by its name below ``cartseesaw``."""
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def import_graph() -> dict[str, set[str]]:
    """Module -> the package modules it imports (function-level imports included).

    ``from .x import y`` counts as an import of ``x.y`` when that is a module, else of ``x``. A
    module's import of its own package (``from . import RIG_KINDS`` in ``rig.session``) is inside
    that package and does not count; an import of the root ``cartseesaw`` always counts.
    """
    mods = {("cartseesaw." + m).rstrip("."): m for m in modules()}
    paths = modules()

    def resolve(name: str) -> str | None:
        while name not in mods:
            if "." not in name:
                return None
            name = name.rsplit(".", 1)[0]
        return mods[name]

    graph: dict[str, set[str]] = {m: set() for m in paths}
    for mod, path in paths.items():
        package = ("cartseesaw." + mod).rstrip(".")
        if path.name != "__init__.py":
            package = package.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                stem = node.module or ""
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    stem = ".".join(base + ([stem] if stem else []))
                targets = [f"{stem}.{a.name}" for a in node.names]
            for target in targets:
                found = resolve(target)
                if found is None or found == mod or (found and mod.startswith(found + ".")):
                    continue
                graph[mod].add(found)
    return graph


def layer(mod: str) -> float:
    """The layer of a module: its longest dotted prefix in :data:`LAYERS`."""
    parts = mod.split(".") if mod else [""]
    for i in range(len(parts), 0, -1):
        key = ".".join(parts[:i])
        if key in LAYERS:
            return LAYERS[key]
    raise AssertionError(f"cartseesaw.{mod} has no layer: add it to LAYERS in {__file__}")


def top(mod: str) -> str:
    return mod.split(".")[0]


def allowed(src: str, dst: str) -> bool:
    """Whether ``src`` may import ``dst``."""
    a, b = layer(src), layer(dst)
    if b < a:
        return True
    if b > a:
        return False
    return a <= CORE_TOP or top(src) == top(dst)


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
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
    return found


def without_known(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    return {m: {d for d in ds if (m, d) not in KNOWN} for m, ds in graph.items()}


def test_every_module_has_a_layer():
    for mod in modules():
        layer(mod)


def test_imports_point_down_the_layers():
    graph = without_known(import_graph())
    upward = sorted(
        f"cartseesaw.{src or '(root)'} (layer {layer(src):g}) imports "
        f"cartseesaw.{dst or '(root)'} (layer {layer(dst):g})"
        for src, dsts in graph.items()
        for dst in dsts
        if not allowed(src, dst)
    )
    assert not upward, "imports that point up:\n" + "\n".join(upward)


def test_no_import_cycle():
    found = cycles(without_known(import_graph()))
    assert not found, "import cycles: " + "; ".join(" <-> ".join(c) for c in found)


def test_known_exceptions_still_exist():
    """A KNOWN edge that is gone must leave the list (so the list only ever shrinks)."""
    graph = import_graph()
    stale = sorted(f"{a} -> {b}" for a, b in KNOWN if b not in graph.get(a, set()))
    assert not stale, "remove from KNOWN: " + ", ".join(stale)


def test_the_checker_sees_function_level_and_upward_imports(tmp_path, monkeypatch):
    """The graph reads imports inside functions, and an upward one fails the rule."""
    pkg = tmp_path / "cartseesaw"
    (pkg / "sim").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "plant.py").write_text("def f():\n    from .sim import engine\n")
    (pkg / "sim" / "__init__.py").write_text("")
    (pkg / "sim" / "engine.py").write_text("from .. import plant\n")
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", pkg)
    graph = import_graph()
    assert graph["plant"] == {"sim.engine"}
    assert graph["sim.engine"] == {"plant"}
    assert not allowed("plant", "sim.engine")
    assert cycles(graph) == [["plant", "sim.engine"]]


OPTIONAL = ["matplotlib", "gymnasium", "fastapi", "uvicorn", "nidaqmx", "dask", "distributed"]


def test_core_import_loads_no_optional_dependency():
    code = (
        "import sys, cartseesaw, cartseesaw.scenario, cartseesaw.sim; "
        f"print([m for m in {OPTIONAL!r} if m in sys.modules])"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip() == "[]"
