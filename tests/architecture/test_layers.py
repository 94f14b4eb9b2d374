"""The package's import graph follows its layers (docs/design.md, "Layers"): no circle, and
no module imports from a layer above its own — imports inside functions included."""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "phverify"

LAYERS = ("core", "schemes", "numeric", "certify", "ocp", "properties", "run", "report")
TOP = len(LAYERS)   # cli, api, pytest_plugin, testing, bench, strategies, examples, templates


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path) -> set[str]:
    """Every phverify module that ``path`` imports, anywhere in the file."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "phverify"}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            if module.split(".")[0] != "phverify":
                continue
            for alias in node.names:   # `from phverify.ocp import starts` imports the module phverify.ocp.starts
                sub = f"{module}.{alias.name}"
                found.add(sub if _exists(sub) else module)
    return found - {name}


def _exists(module: str) -> bool:
    base = PACKAGE.parent / module.replace(".", "/")
    return base.with_suffix(".py").exists() or (base / "__init__.py").exists()


def layer(module: str) -> int:
    parts = module.split(".")
    if len(parts) == 1:
        return TOP + 1          # the package root re-exports the public names lazily
    return LAYERS.index(parts[1]) if parts[1] in LAYERS else TOP


def graph() -> dict[str, set[str]]:
    return {module_name(p): imported_modules(p) for p in PACKAGE.rglob("*.py")}


def test_no_module_imports_from_a_higher_layer():
    upward = sorted(f"{m} -> {d}" for m, deps in graph().items() for d in deps if layer(d) > layer(m))
    assert upward == []


def test_the_import_graph_has_no_circle():
    edges = graph()
    state: dict[str, int] = {}
    cycles = []

    def visit(node: str, trail: list[str]) -> None:
        state[node] = 1
        for dep in sorted(edges.get(node, ())):
            if state.get(dep) == 1:
                cycles.append(trail[trail.index(dep):] + [dep])
            elif dep not in state:
                visit(dep, trail + [dep])
        state[node] = 2

    for node in sorted(edges):
        if node not in state:
            visit(node, [node])
    assert cycles == []


def test_the_core_layer_does_not_load_casadi():
    code = ("import sys, phverify.core.model, phverify.core.discrete, phverify.core.qq, phverify.schemes; "
            "print('casadi' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_the_property_registry_is_the_only_table_of_properties():
    """No module outside phverify/properties/ spells out the properties in a table (a dict, list,
    tuple or set literal naming three or more of them): the registry is the one source."""
    from phverify.properties import REGISTRY
    names = {spec.name for spec in REGISTRY} | {a for spec in REGISTRY for a in spec.aliases}
    tables = []
    for path in PACKAGE.rglob("*.py"):
        if path.parent.name == "properties":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            items = node.keys if isinstance(node, ast.Dict) else \
                node.elts if isinstance(node, (ast.List, ast.Tuple, ast.Set)) else []
            named = {i.value for i in items if isinstance(i, ast.Constant) and i.value in names}
            if len(named) >= 3:
                tables.append(f"{path.relative_to(PACKAGE)}:{node.lineno}")
    assert tables == []
