"""The package's layout: layers that import only from the layers before them, and no cycles.

Read from the source (every ``import``, including those inside functions), so a deferred import
cannot hide a cycle. The layers, lowest first, are the README's layout table.
"""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "jaxsph"

#: Lowest first; a module may import from its own layer and the ones before it.
LAYERS = (
    ("core",),
    ("neighbours",),
    ("physics",),
    ("config", "keys", "presets"),
    ("io",),
    ("engine",),
    ("analysis",),
    ("scenes",),
    ("drivers",),
    ("studies",),
    ("reproduction",),
)
RANK = {unit: rank for rank, units in enumerate(LAYERS) for unit in units}


def _modules() -> dict[str, Path]:
    found = {}
    for path in PACKAGE.rglob("*.py"):
        parts = ("jaxsph", *path.relative_to(PACKAGE).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        found[".".join(parts)] = path
    return found


def _imports(name: str, path: Path, modules) -> set[str]:
    """The package's modules that ``name`` imports (a submodule where one is named)."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name in modules}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*up, *([base] if base else [])])
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.add(sub if sub in modules else base)
    return {m for m in out if m in modules and m != name}


def _graph():
    modules = _modules()
    return {name: _imports(name, path, modules) for name, path in modules.items()}


def _unit(name: str) -> str | None:
    parts = name.split(".")
    return parts[1] if len(parts) > 1 and parts[1] != "__main__" else None


def test_the_readme_layout_table_lists_every_layer_in_order():
    readme = (PACKAGE.parent / "README.md").read_text(encoding="utf-8")
    table = readme.split("## Layout", 1)[1].split("\n## ", 1)[0]
    listed = []
    for row in table.splitlines():
        if row.startswith("| `jaxsph/") and not row.startswith("| `jaxsph/__init__"):
            first = row.split("`")[1].removeprefix("jaxsph/").removesuffix("/")
            listed.append(first.removesuffix(".py"))
            for other in row.split("|")[1].split("`")[3::2]:  # further files of the row
                assert (PACKAGE / other).is_file(), other
            assert (PACKAGE.parent / row.split("`")[1]).exists(), row
    assert [RANK[unit] for unit in listed] == list(range(len(LAYERS)))


def test_every_module_belongs_to_a_layer():
    units = {_unit(m) for m in _graph()} - {None}
    assert units <= set(RANK), f"modules outside the layers: {sorted(units - set(RANK))}"
    assert len(units) == len(RANK)  # and every layer named here exists


def test_no_module_imports_from_a_layer_above_it():
    upward = [
        f"{name} -> {dep}"
        for name, deps in _graph().items()
        if _unit(name) is not None
        for dep in deps
        if _unit(dep) is not None and RANK[_unit(dep)] > RANK[_unit(name)]
    ]
    assert upward == []
    # the public face imports nothing at import time: its names are loaded on first use
    assert _graph()["jaxsph"] == {"jaxsph.core.lazy"}


def test_no_import_cycles():
    graph = _graph()
    state, cycles = {}, []

    def visit(node, trail):
        state[node] = "open"
        for dep in sorted(graph[node]):
            if state.get(dep) == "open":
                cycles.append(" -> ".join([*trail[trail.index(dep) :], dep]))
            elif dep not in state:
                visit(dep, [*trail, dep])
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert cycles == []
