"""The package's layering, read from its source: no import cycles, pure strategies.

Every ``import`` and ``from ... import`` of every module counts, including those inside
functions and under ``TYPE_CHECKING``: a lazy import is still a dependency.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "coop_qp"

# Layers from the bottom up; a module may import its own layer and the layers below.
LAYERS: tuple[tuple[str, ...], ...] = (
    (
        "exceptions",
        "spatial",
        "params",
        "plugins",
        "outputs",
        "status",
        "version",
        "text",
        "bounds",
        "arguments",
        "display",
    ),
    ("kernels",),
    ("arms",),
    ("models",),
    ("qp",),
    ("allocators",),
    ("controllers",),
    ("scenario",),
    ("simulation",),
    ("metrics", "reports", "plotting", "visualization"),
    ("api", "warmup"),
    ("studies",),
    ("cli", "terminal", "__init__"),
)

# What a strategy may never see: the simulator, the viewer, the run log, task files, fronts.
FORBIDDEN_FOR_STRATEGIES = (
    "coop_qp.simulation",
    "coop_qp.visualization",
    "coop_qp.scenario",
    "coop_qp.metrics",
    "coop_qp.reports",
    "coop_qp.plotting",
    "coop_qp.api",
    "coop_qp.studies",
    "coop_qp.cli",
    "mujoco",
    "meshcat",
)


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    """Absolute names of everything ``path`` imports (relative imports resolved)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    me = _module_name(path).split(".")
    package = me if path.name == "__init__.py" else me[:-1]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                name = ".".join([*base, node.module] if node.module else base)
            else:
                name = node.module or ""
            out.add(name)
            # ``from coop_qp.x import y`` may import the submodule coop_qp.x.y
            out.update(f"{name}.{alias.name}" for alias in node.names)
    return out


def _graph() -> dict[str, set[str]]:
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        graph[name] = {m for m in _imports(path) if m in modules and m != name}
    return graph


GRAPH = _graph()


def _layer(module: str) -> int:
    parts = module.split(".")
    top = parts[1] if len(parts) > 1 else "__init__"
    for k, names in enumerate(LAYERS):
        if top in names:
            return k
    raise AssertionError(f"{module} is in no layer: add its folder to LAYERS in {__file__}")


def _is_package_init(module: str) -> bool:
    return (PACKAGE.parent / module.replace(".", "/") / "__init__.py").is_file()


def test_every_module_has_a_layer():
    """Each module of the package belongs to one of the declared layers."""
    for module in GRAPH:
        _layer(module)


def test_no_import_cycles():
    """The import graph inside coop_qp has no cycle (depth-first search, every import)."""
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        path.append(m)
        for n in sorted(GRAPH[m]):
            if state.get(n) == 1:
                # A package's __init__ that re-exports its own modules is not a cycle.
                if _is_package_init(n) and m.startswith(n + "."):
                    continue
                cycle = path[path.index(n) :] + [n]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if n not in state:
                visit(n)
        path.pop()
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m)


def test_dependencies_point_down():
    """No module imports a module of a higher layer (dynamics -> models -> strategies -> fronts)."""
    up = [
        f"{m} (layer {_layer(m)}) imports {n} (layer {_layer(n)})"
        for m, deps in GRAPH.items()
        for n in deps
        if _layer(n) > _layer(m)
    ]
    assert not up, "\n".join(sorted(up))


@pytest.mark.parametrize("folder", ["controllers", "allocators"])
def test_strategies_are_pure(folder):
    """Nothing in controllers/ or allocators/ imports the simulator, the viewer, the run log,
    the task-file layer, the reports or a front end."""
    bad = []
    for path in (PACKAGE / folder).rglob("*.py"):
        for name in _imports(path):
            if any(name == f or name.startswith(f + ".") for f in FORBIDDEN_FOR_STRATEGIES):
                bad.append(f"{_module_name(path)} imports {name}")
    assert not bad, "\n".join(sorted(bad))


def test_generic_qp_toolkit_knows_no_robot():
    """coop_qp.qp (outside qp/cooperative) imports nothing of the package but its errors."""
    for module, deps in GRAPH.items():
        if module.startswith("coop_qp.qp") and not module.startswith("coop_qp.qp.cooperative"):
            # kernels/ are array loops that know no robot either
            others = {d for d in deps if not d.startswith(("coop_qp.qp", "coop_qp.kernels"))} - {
                "coop_qp.exceptions"
            }
            assert not others, f"{module} imports {sorted(others)}"


def test_controllers_are_not_handed_the_truth():
    """A controller's build function receives the team (with the believed object), the
    trajectory, an allocator and its parameters: no task file, no true object."""
    import inspect

    from coop_qp.controllers.registry import BUILTIN_CONTROLLERS

    for entry in BUILTIN_CONTROLLERS:
        params = list(inspect.signature(entry.build).parameters)
        assert len(params) == 4, f"{entry.name}: build{tuple(params)}"
    for path in (PACKAGE / "controllers").rglob("*.py"):
        text = path.read_text()
        assert "truth" not in text.replace("the truth", ""), f"{path.name} mentions a truth"
