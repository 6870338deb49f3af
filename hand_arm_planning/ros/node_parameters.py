# SPDX-License-Identifier: BSD-3-Clause
"""The node's ROS parameters, generated from the one schema (hand_arm_planning/method/parameters.py).

`NodeParameters` declares every key of PLANNER_PARAMETERS and NODE_PARAMETERS on a node, with
a ParameterDescriptor made from the schema (type, description, range, read-only), reads the
planner's values back and checks every change through the schema (the on-set-parameters
callback: a refused value's reason names the key). Adding a parameter is a schema-only
change: one line in PLANNER_PARAMETERS (passed to every plan as an override) or
NODE_PARAMETERS (read by the node with `value(name)`), its default in config/planner.yaml
and the docs/ros.md tables rewritten by tools/ros_param_tables.py (tests check both).
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)
from rclpy.exceptions import ParameterUninitializedException
from rclpy.parameter import Parameter as RosParameter

from hand_arm_planning.method.parameters import NODE_PARAMETERS, PLANNER_PARAMETERS, Parameter, PlannerConfig
from hand_arm_planning.resources import data_path

PLANNER_KEYS = tuple(p.name for p in PLANNER_PARAMETERS)
NODE_SCHEMA = {p.name: p for p in NODE_PARAMETERS}
SCHEMA = {**{p.name: p for p in PLANNER_PARAMETERS}, **NODE_SCHEMA}

_ROS_TYPES = {"bool": ParameterType.PARAMETER_BOOL, "int": ParameterType.PARAMETER_INTEGER,
              "float": ParameterType.PARAMETER_DOUBLE, "str": ParameterType.PARAMETER_STRING,
              "float_list": ParameterType.PARAMETER_DOUBLE_ARRAY}


def descriptor(p: Parameter) -> ParameterDescriptor:
    """The ROS descriptor of a schema Parameter: type, description (with the range and whether
    the lower bound is open), read-only, and an integer or floating-point range for numbers.
    ROS ranges are closed: an open lower bound (max_time > 0) is checked by the schema."""
    text = p.description
    rng = p.range_text()
    if rng:
        text += f" (range {rng}" + (", each element" if p.type == "float_list" else "") + ")"
    if p.length:
        text += f"; {p.length} numbers"
    if p.optional:
        text += "; may be left unset"
    d = ParameterDescriptor(description=text, read_only=p.read_only, type=_ROS_TYPES[p.type])
    if p.type == "int" and p.low is not None and p.high is not None:
        d.integer_range = [IntegerRange(from_value=int(p.low), to_value=int(p.high), step=1)]
    elif p.type == "float" and p.low is not None and p.high is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(p.low), to_value=float(p.high), step=0.0)]
    return d


def ros_value(p: Parameter, value):
    """A schema value as ROS declares it (lists for float_list, float for doubles)."""
    if value is None:
        return None
    if p.type == "float_list":
        return [float(v) for v in value]
    if p.type == "float":
        return float(value)
    return value


def check_pmd_file(value: str):
    """What only the node checks of pmd_file: the file exists (relative: in the share directory;
    empty: the robot file's, checked with the robot file)."""
    if value == "":
        return
    p = Path(value)
    if not (p.is_file() or (not p.is_absolute() and data_path(value).is_file())):
        raise ValueError(f"pmd_file {value!r}: no such file (relative paths are looked up in {data_path('')})")


def integers_as_doubles(params) -> list:
    """rclpy's pre-set-parameters callback: an integer given for a floating-point key
    (`ros2 param set /hand_arm_planner max_time 5`) becomes the double it means, and a list of
    integers for a list of floats likewise; rclpy would refuse them as the wrong type. Anything
    else passes as it is (rclpy refuses other wrong types, the schema bad values)."""
    out = []
    for p in params:
        kind = SCHEMA[p.name].type if p.name in SCHEMA else None
        if kind == "float" and p.type_ == RosParameter.Type.INTEGER:
            p = RosParameter(p.name, RosParameter.Type.DOUBLE, float(p.value))
        elif kind == "float_list" and p.type_ == RosParameter.Type.INTEGER_ARRAY:
            p = RosParameter(p.name, RosParameter.Type.DOUBLE_ARRAY, [float(v) for v in p.value])
        out.append(p)
    return out


class NodeParameters:
    """Every schema key declared on `node`: planner keys default to `base_config`'s values
    (config/planner.yaml), node keys to the schema's defaults; then values given at start-up
    (-p, --params-file) apply. `checks` {name: value -> None, ValueError} add what only the node
    can check (e.g. a scene configuration's name); pmd_file's file is checked here."""

    def __init__(self, node, base_config: PlannerConfig, checks: dict[str, Callable] | None = None):
        self.node = node
        self.base_config = base_config
        self.checks = {"pmd_file": check_pmd_file, **(checks or {})}
        for key, p in SCHEMA.items():
            value = ros_value(p, getattr(base_config, key) if key in PLANNER_KEYS else p.default)
            if value is None:  # optional and not set (target_point)
                node.declare_parameter(key, RosParameter.Type.DOUBLE_ARRAY, descriptor(p))
            else:
                node.declare_parameter(key, value, descriptor(p))

    def value(self, name: str):
        return self.node.get_parameter(name).value

    def planner_values(self, changes: dict | None = None) -> dict:
        """The planner keys' current values (with `changes` applied), as PlannerConfig takes them."""
        values = {}
        for key in PLANNER_KEYS:
            try:
                values[key] = self.node.get_parameter(key).value
            except ParameterUninitializedException:  # target_point not set
                values[key] = None
        values.update(changes or {})
        for key, v in values.items():
            if SCHEMA[key].type == "float_list" and v is not None and not isinstance(v, str):
                values[key] = None if (SCHEMA[key].optional and len(v) == 0) else list(v)
        return values

    def planner_config(self, values: dict | None = None) -> PlannerConfig:
        """The planner's config of `values` (default: the current ones); the schema checks each
        value, ValueError naming the key."""
        return self.base_config.updated(**(self.planner_values() if values is None else values))

    def check(self, name: str, value):
        """The schema's check of a node key, then the node's own check of the key (if any)."""
        if name in NODE_SCHEMA:
            NODE_SCHEMA[name].check(value, "node parameter")
        if name in self.checks:
            self.checks[name](value)

    def check_current(self, names):
        """Check the current values of `names` (start-up); ValueError naming the key."""
        for name in names:
            self.check(name, self.value(name))

    def check_changes(self, changes: dict):
        """A set of changes {name: value} as one: ValueError naming the key when one is refused
        (a read-only node key, a value the schema refuses, a missing PMD file)."""
        planner = {}
        for name, value in changes.items():
            if name in PLANNER_KEYS:
                planner[name] = value
            elif name in NODE_SCHEMA:
                if NODE_SCHEMA[name].read_only:
                    raise ValueError(f"{name} is read-only (set it at start-up)")
                self.check(name, value)
        if planner:
            self.planner_config(self.planner_values(planner))
            if "pmd_file" in planner:
                self.check("pmd_file", planner["pmd_file"])

    def on_set(self, params) -> SetParametersResult:
        """The on-set-parameters callback: all of `params` or none, the reason naming the key."""
        try:
            self.check_changes({p.name: p.value for p in params})
        except ValueError as exc:
            self.node.get_logger().warning(f"parameter change refused: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)
