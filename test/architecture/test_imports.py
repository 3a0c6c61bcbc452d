"""The package's import structure: no cycles, and a core that runs without ROS.

The import graph is read statically from every module's source (module-level and function-level
imports alike), so a cycle hidden inside a function still fails here.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
PACKAGES = ("road_id", "msg_adapters")
# Everything but these is the numerical core and must import without rclpy.
NOT_CORE = ("road_id.nodes", "road_id.cli", "road_id.io.bag_drive", "msg_adapters")


def _modules() -> dict[str, Path]:
    found = {}
    for package in PACKAGES:
        for path in (REPO / package).rglob("*.py"):
            parts = list(path.relative_to(REPO).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """Project modules that ``name`` imports (resolving relative imports and from-imports)."""
    tree = ast.parse(path.read_text(), str(path))
    is_package = path.name == "__init__.py"
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = name.split(".") if is_package else name.split(".")[:-1]
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            targets = [f"{base}.{a.name}" for a in node.names] + [base]
        else:
            continue
        for target in targets:
            while target and target not in known:
                target = target.rpartition(".")[0]
            if target and target != name:
                out.add(target)
    return out


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    known = set(modules)
    return {name: _imports(name, path, known) for name, path in modules.items()}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_the_detector_finds_a_cycle() -> None:
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_no_import_cycle() -> None:
    graph = _graph()
    assert len(graph) > 50
    # A package's __init__ re-exporting its own modules is not a cycle between modules.
    for name, deps in graph.items():
        graph[name] = {d for d in deps if not name.startswith(d + ".")}
    cycle = _cycle(graph)
    assert cycle is None, " -> ".join(cycle or [])


def _is_core(module: str) -> bool:
    return not any(module == p or module.startswith(p + ".") for p in NOT_CORE)


def test_the_core_imports_nothing_outside_the_core() -> None:
    graph = _graph()
    leaks = {
        name: sorted(d for d in deps if not _is_core(d))
        for name, deps in graph.items()
        if _is_core(name)
    }
    assert not {k: v for k, v in leaks.items() if v}


BLOCK_ROS = """
import importlib, sys
class Block:
    def find_spec(self, name, path=None, target=None):
        root = name.split('.')[0]
        if root in ('rclpy', 'rosidl_runtime_py', 'sensor_msgs', 'geometry_msgs', 'nav_msgs',
                    'std_msgs', 'diagnostic_msgs', 'rosgraph_msgs', 'builtin_interfaces',
                    'rcl_interfaces', 'launch', 'launch_ros'):
            raise ImportError('blocked: ' + name)
sys.meta_path.insert(0, Block())
for name in sys.argv[1:]:
    importlib.import_module(name)
print('imported', len(sys.argv) - 1)
"""


def test_the_core_imports_without_rclpy() -> None:
    core = sorted(name for name in _modules() if _is_core(name))
    assert "road_id.identification.registry" in core and "road_id.model.simulation" in core
    out = subprocess.run(
        [sys.executable, "-c", BLOCK_ROS, *core],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert f"imported {len(core)}" in out.stdout


def test_no_module_is_longer_than_500_lines() -> None:
    long = {
        name: n
        for name, path in _modules().items()
        if (n := len(path.read_text().splitlines())) > 500
    }
    assert not long
