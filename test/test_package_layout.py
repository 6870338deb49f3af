# SPDX-License-Identifier: BSD-3-Clause
"""The package's layering, read from its source: no import cycle anywhere (imports inside
functions counted), and ROS imported by the node layer (ros/) only."""
import ast
from pathlib import Path

import hand_arm_planning

PACKAGE = Path(hand_arm_planning.__file__).resolve().parent


def _modules() -> dict:
    out = {}
    for f in sorted(PACKAGE.rglob("*.py")):
        parts = ("hand_arm_planning",) + f.relative_to(PACKAGE).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = f
    return out


def _imports(name: str, path: Path, known) -> tuple[set, set]:
    """(the package's modules `name` imports, anywhere in the file; the top-level packages it imports)."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    own, external = set(), set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            candidates = [module] + [f"{module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            candidates = [a.name for a in node.names]
        else:
            continue
        external.update(c.split(".")[0] for c in candidates[:1])
        own.update(c for c in candidates if c in known and c != name)
    return own, external


def _cycles(graph: dict) -> list:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle_in_the_package():
    modules = _modules()
    graph = {name: _imports(name, path, modules)[0] for name, path in modules.items()}
    assert len(graph) > 50 and graph["hand_arm_planning.method.planner"]  # the walk found the package
    assert _cycles(graph) == []


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_ros_is_imported_by_the_node_layer_only():
    modules = _modules()
    ros = {"rclpy", "rcl_interfaces", "std_msgs", "sensor_msgs", "geometry_msgs", "trajectory_msgs",
           "visualization_msgs", "diagnostic_msgs", "std_srvs", "builtin_interfaces", "launch", "launch_ros"}
    outside = sorted(name for name, path in modules.items()
                     if not name.startswith("hand_arm_planning.ros") and _imports(name, path, modules)[1] & ros)
    assert outside == []


def test_the_node_is_a_thin_shell():
    """planner_node.py turns messages into calls and back: at most 400 lines, and the goal's
    collision check and the publish-or-drop decision live below the ROS layer."""
    text = (PACKAGE / "ros" / "planner_node.py").read_text()
    assert len(text.splitlines()) <= 400
    assert "checker.describe" not in text and "cancel.is_set()" not in text
    assert "check_goal_configuration" in text and "publish_unless_cancelled" in text
