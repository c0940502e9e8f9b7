"""The layering of docs/architecture.md, checked on the import statements of every module.

A torchrt package may import only packages of lower layers (and itself); ``denoise`` may import
only the channel contract and torchrt's public API; no module imports another package's private
names or modules; and no module reaches itself through a chain of imports (an import cycle).
The imports are read from the source (``ast``), so a lazy import inside a function, and one under
``TYPE_CHECKING``, count as well.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Layer of every torchrt package and top-level module (docs/architecture.md).
LAYERS = {
    "torchrt.channels": 0, "torchrt.checks": 0, "torchrt.keys": 0, "torchrt.native": 0,
    "torchrt.io": 1, "torchrt.geometry": 1, "torchrt.sampling": 1,
    "torchrt.camera": 2,
    "torchrt.scene": 3,
    "torchrt.lights": 4, "torchrt.materials": 4,
    "torchrt.integrators": 5, "torchrt.film": 5,
    "torchrt.rendering": 6,
    "torchrt.execution": 7, "torchrt.study": 7, "torchrt.testing": 7,
    "torchrt.cli": 8, "torchrt.cli_outputs": 7, "torchrt.__main__": 9, "torchrt": 8,
}  # fmt: skip
#: What ``denoise`` may import of torchrt: the contract and the public API.
DENOISE_MAY_IMPORT = {
    "torchrt", "torchrt.channels", "torchrt.io", "torchrt.execution", "torchrt.study", "torchrt.native",
}  # fmt: skip


def _module_name(path: Path) -> str:
    name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    return name.removesuffix(".__init__")


def _package(module: str) -> str:
    """The unit of layering: ``torchrt.<first part>``, or ``torchrt`` itself, or ``denoise``."""
    parts = module.split(".")
    if parts[0] == "denoise":
        return "denoise"
    return ".".join(parts[:2]) if len(parts) > 1 else parts[0]


def _imports(path: Path) -> list[tuple[int, str, list[str]]]:
    """(line, imported module, imported names) of every import in a file, relative ones resolved."""
    tree = ast.parse(path.read_text(), filename=str(path))
    here = _module_name(path).split(".")
    if path.name != "__init__.py":
        here = here[:-1]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(here[: len(here) - node.level + 1] + ([base] if base else []))
            found.append((node.lineno, base, [a.name for a in node.names]))
    return [(line, mod, names) for line, mod, names in found if mod.split(".")[0] in ("torchrt", "denoise")]


def _sources() -> list[Path]:
    return sorted([*ROOT.joinpath("torchrt").rglob("*.py"), *ROOT.joinpath("denoise").rglob("*.py")])


def test_every_package_has_a_layer():
    packages = {_package(_module_name(p)) for p in _sources()} - {"denoise"}
    assert packages <= set(LAYERS), f"packages without a layer in docs/architecture.md: {packages - set(LAYERS)}"


def _violations(me: str, imports: list[tuple[int, str, list[str]]]) -> list[str]:
    """What is wrong with the imports of a module of package ``me``."""
    bad = []
    for line, module, names in imports:
        other = _package(module)
        if other == me:
            continue
        if me == "denoise":
            if module not in DENOISE_MAY_IMPORT:
                bad.append(f"line {line}: denoise imports {module} (only the contract and the public API)")
        elif other == "denoise":
            bad.append(f"line {line}: torchrt imports denoise ({module}); denoise sits beside torchrt, not below it")
        elif LAYERS[other] >= LAYERS[me]:
            bad.append(f"line {line}: {me} (layer {LAYERS[me]}) imports {module} (layer {LAYERS[other]})")
        private = [n for n in names if n.startswith("_") and n != "__version__"]
        if private:
            bad.append(f"line {line}: imports private name(s) {private} of {module}")
        if any(part.startswith("_") for part in module.split(".")[1:]):
            bad.append(f"line {line}: imports the private module {module} of another package")
    return bad


@pytest.mark.parametrize("path", _sources(), ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_follow_the_layers(path):
    bad = _violations(_package(_module_name(path)), _imports(path))
    assert not bad, f"{path.relative_to(ROOT)}:\n" + "\n".join(bad)


def test_the_check_catches_each_kind_of_violation():
    assert _violations("torchrt.io", [(3, "torchrt.integrators.output", ["CHANNELS"])])  # io -> integrators
    assert _violations("torchrt.geometry", [(1, "torchrt.scene.scene", ["Scene"])])  # geometry -> above it
    assert _violations("torchrt.sampling", [(1, "torchrt.film", ["Film"])])
    assert _violations("denoise", [(1, "torchrt.film.pooled", ["pooled_variance"])])  # denoise -> internals
    assert _violations("torchrt.rendering", [(1, "denoise", ["svgf"])])  # torchrt never imports denoise
    assert _violations("torchrt.rendering", [(1, "torchrt.film.accumulator", ["_secret"])])  # private name
    assert _violations("torchrt.rendering", [(1, "torchrt.film._internal", ["x"])])  # private module
    assert not _violations("torchrt.rendering", [(1, "torchrt.film.accumulator", ["Accumulator"])])
    assert not _violations("denoise", [(1, "torchrt.channels", ["check_frame"])])


# --- no import cycles ----------------------------------------------------------------------------


def _import_graph() -> dict[str, dict[str, int]]:
    """Module -> {imported module: line} over torchrt/ and denoise/, every import statement counted.

    ``from a.b import c`` imports the module ``a.b.c`` when there is one, else ``a.b``; ``import a.b``
    imports ``a.b`` (the packages above it are left out: importing them runs no code of the importer's).
    """
    modules = {_module_name(p): p for p in _sources()}
    graph: dict[str, dict[str, int]] = {}
    for name, path in modules.items():
        edges: dict[str, int] = {}
        for line, module, names in _imports(path):
            targets = [f"{module}.{n}" for n in names if f"{module}.{n}" in modules]
            if len(targets) < len(names) or not names:
                targets.append(module)
            for wanted in targets:
                target = wanted
                while target not in modules and "." in target:
                    target = target.rsplit(".", 1)[0]
                if target in modules and target != name:
                    edges.setdefault(target, line)
        graph[name] = edges
    return graph


def _cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, {}):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_import_cycles():
    """No module imports, through any chain of imports (lazy and TYPE_CHECKING ones included), itself."""
    graph = _import_graph()
    cycles = _cycles(graph)
    lines = []
    for component in cycles:
        edges = [f"{a} -> {b} (line {graph[a][b]})" for a in component for b in graph[a] if b in component]
        lines.append("cycle among " + ", ".join(component) + ":\n  " + "\n  ".join(edges))
    assert not cycles, "\n".join(lines)


def test_the_cycle_check_sees_a_cycle_and_resolves_submodules():
    assert _cycles({"a": {"b": 1}, "b": {"c": 2}, "c": {"a": 3}, "d": {"a": 4}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b": 1}, "b": {}}) == []
    graph = _import_graph()
    # ``from torchrt.lights.light_bvh import native`` in tree.py is an import of the submodule
    assert "torchrt.lights.light_bvh.native" in graph["torchrt.lights.light_bvh.tree"]
    assert "denoise.results" in graph["denoise.report"] and "denoise.evaluate" not in graph["denoise.report"]
    assert "denoise.report" in graph["denoise.evaluate"]  # a lazy import inside main() counts
