"""Imports run one way.  Every import of every module of ``yadelib/`` and ``analysis/`` (read
with ``ast``, so imports inside functions count too) is an edge of a graph; the test fails on an
edge against the declared layer order and on any cycle.

Layer order (a module may import its own layer and the layers it lists):

    base      fileio, materials
    scene     the scene types and what they are validated with: psd, contact, laws, config
              (a law's fields and checks are part of the scene, so the laws sit here; their
              YADE objects are built only when the engine asks, inside the law's functions)
    geometry  periodicity, minimum image, the contact search, the height map
    bed       the bed type, synthetic beds, the package's re-exports, the provenance schema
    process   insertion, levelling, the layer plan, the thread and rank counts: engine-free steps of a run
    engines   YADE (engine, deposition, layers, batchrun), LAMMPS, the two-body impacts of both (impact)
    analysis  the measures: base, scene, geometry and bed only, never the process or an engine

A yadelib module missing from ``LAYERS`` counts as ``engines`` (it may use everything in
yadelib, and nothing lower may use it): declare its layer here when it belongs lower."""
import ast
import os

import pytest

pytestmark = pytest.mark.engine_free

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGES = ("yadelib", "analysis")

LAYERS = {
    "base": ("yadelib.fileio", "yadelib.materials"),
    "scene": ("yadelib.psd", "yadelib.contact", "yadelib.laws", "yadelib.fidelity", "yadelib.config"),
    "geometry": ("yadelib.geometry", "yadelib.locality"),
    "bed": ("yadelib.bed", "yadelib.synthetic", "yadelib", "yadelib.provenance"),
    "process": ("yadelib.insertion", "yadelib.levelling", "yadelib.layer_plan", "yadelib.threads", "yadelib.ranks",
                "yadelib.spreading"),
    "engines": ("yadelib.engine", "yadelib.deposition", "yadelib.lammps", "yadelib.lammps_spread", "yadelib.layers", "yadelib.batchrun",
                "yadelib.impact"),
    "analysis": ("analysis",),
}
MAY_IMPORT = {
    "base": (),
    "scene": ("base",),
    "geometry": ("base", "scene"),
    "bed": ("base", "scene", "geometry"),
    "process": ("base", "scene", "geometry", "bed"),
    "engines": ("base", "scene", "geometry", "bed", "process"),
    "analysis": ("base", "scene", "geometry", "bed"),
}


def module_files(root=ROOT):
    """{module name: path} of every .py file of the packages."""
    out = {}
    for pkg in PACKAGES:
        for folder, _, files in os.walk(os.path.join(root, pkg)):
            for f in files:
                if f.endswith(".py"):
                    rel = os.path.relpath(os.path.join(folder, f), root)[:-3].replace(os.sep, ".")
                    out[rel[:-len(".__init__")] if rel.endswith(".__init__") else rel] = os.path.join(folder, f)
    return out


def imports_of(name, path, known):
    """Modules of ours that ``name`` (file ``path``) imports anywhere in its body."""
    is_package = path.endswith("__init__.py")
    with open(path) as fh:
        tree = ast.parse(fh.read(), path)
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = name.split(".") if is_package else name.split(".")[:-1]
                parts = parts[:len(parts) - (node.level - 1)]
                base = ".".join(parts + ([node.module] if node.module else []))
            else:
                base = node.module
            targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base for alias in node.names]
        else:
            continue
        for t in targets:
            # "import yadelib.bed" names the module yadelib.bed; keep the longest known prefix
            parts = t.split(".")
            for k in range(len(parts), 0, -1):
                cand = ".".join(parts[:k])
                if cand in known:
                    if cand != name:
                        found.add(cand)
                    break
    return found


def import_graph(root=ROOT):
    """{module: set of our modules it imports}."""
    files = module_files(root)
    return {name: imports_of(name, path, files) for name, path in files.items()}


def layer_of(module):
    """The declared layer of ``module`` (longest matching prefix); undeclared yadelib modules
    count as "engines"."""
    best, layer = -1, None
    for name, prefixes in LAYERS.items():
        for p in prefixes:
            # an entry names a module and, for a subpackage or "analysis", what lies inside it;
            # "yadelib" names only the package's __init__
            inside = p != "yadelib" and module.startswith(p + ".")
            if (module == p or inside) and len(p) > best:
                best, layer = len(p), name
    if layer is None and module.split(".")[0] == "yadelib":
        layer = "engines"
    return layer


def back_edges(graph):
    """Edges (a, b, layer a, layer b) where a's layer may not import b's."""
    bad = []
    for a, targets in sorted(graph.items()):
        la = layer_of(a)
        for b in sorted(targets):
            lb = layer_of(b)
            if lb != la and lb not in MAY_IMPORT[la]:
                bad.append((a, b, la, lb))
    return bad


def cycles(graph):
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def test_layers_of_declared_and_undeclared_modules():
    assert layer_of("yadelib") == "bed" and layer_of("yadelib.laws.viscoelastic") == "scene"
    assert layer_of("analysis.studies") == "analysis" and layer_of("yadelib.something_new") == "engines"


def test_the_graph_sees_local_and_relative_imports():
    graph = import_graph()
    assert "yadelib.psd" in graph["yadelib.config"]          # from .psd import ... (top level)
    assert "yadelib.engine" in graph["yadelib.deposition"]   # from . import engine (inside a function)
    assert "yadelib.bed" in graph["analysis.coordination"]   # from yadelib.bed import ...
    assert "yadelib.geometry" in graph["analysis.coordination"]  # from yadelib import geometry


def test_imports_follow_the_layers():
    bad = back_edges(import_graph())
    assert not bad, "imports against the layer order (module, imported, layers):\n" + "\n".join(map(str, bad))


def test_no_import_cycles():
    found = cycles(import_graph())
    assert not found, f"import cycles: {found}"


def test_no_line_of_yadelib_reads_as_an_import_of_analysis():
    """The plain-text check: no line of yadelib, docstrings included, starts with an import of
    analysis (``grep -rnE "^\\s*(from|import) analysis" yadelib`` prints nothing)."""
    import re

    found = []
    for name, path in module_files().items():
        if name.split(".")[0] == "yadelib":
            with open(path) as fh:
                found += [f"{path}:{k}" for k, line in enumerate(fh, 1) if re.match(r"\s*(from|import) analysis", line)]
    assert not found


def test_yadelib_never_imports_analysis():
    graph = import_graph()
    bad = {a: sorted(t for t in b if t.split(".")[0] == "analysis") for a, b in graph.items()
           if a.split(".")[0] == "yadelib"}
    assert not {a: b for a, b in bad.items() if b}


def test_the_checks_catch_what_they_are_for():
    """A cycle of two scene modules kept open by a function-local import, and a geometry module
    that uses the levelling, are both found."""
    graph = {"yadelib.config": {"yadelib.psd"}, "yadelib.psd": {"yadelib.config"},
             "yadelib.geometry": {"yadelib.levelling"}, "yadelib.levelling": {"analysis.surface"},
             "analysis.surface": {"yadelib.bed"}, "yadelib.bed": set()}
    assert cycles(graph) == [["yadelib.config", "yadelib.psd"]]
    assert back_edges(graph) == [("yadelib.geometry", "yadelib.levelling", "geometry", "process"),
                                 ("yadelib.levelling", "analysis.surface", "process", "analysis")]


def test_a_function_local_import_is_an_edge(tmp_path):
    pkg = tmp_path / "yadelib"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "psd.py").write_text("def f():\n    from .config import Powder\n    return Powder\n")
    (pkg / "config.py").write_text("from . import psd\n")
    (tmp_path / "analysis").mkdir()
    (tmp_path / "analysis" / "__init__.py").write_text("")
    graph = import_graph(str(tmp_path))
    assert graph["yadelib.psd"] == {"yadelib.config"} and graph["yadelib.config"] == {"yadelib.psd"}
    assert cycles(graph) == [["yadelib.config", "yadelib.psd"]]
