# SPDX-License-Identifier: BSD-3-Clause
"""What the node shows of a pick (method/pick.py): ~/result key-values and ~/markers of the object.

`pick_values(result)`: the attached object, the contact count and per contact its finger, link,
distance and point (the phases' start and end times come with every plan's phases).
`attached_markers(system, result, frame_id)`: the held object drawn along the path from the
grasp on (namespace `attached_object`, one marker per `every`-th point of the close and lift,
fading in), so ~/markers shows it carried with the hand. `place_pose_parameter(msg, frames)`:
a ~/place_pose (geometry_msgs/PoseStamped) as the `place_pose` parameter's value;
`set_place_pose(node, msg)` sets it on the node (through its parameter checks).
"""
from __future__ import annotations

import dataclasses

import numpy as np
from rclpy.parameter import Parameter

from hand_arm_planning.method.pick import object_poses
from hand_arm_planning.robot.scene import Scene
from hand_arm_planning.ros.conversions import obstacle_markers, pose_stamped_to_world, quaternion_xyzw

PLACE_POSE = "place_pose"  # the ~/result name of a refused ~/place_pose


def pick_values(result) -> dict:
    """The pick's ~/result key-values ({} for a plan without a pick): with an object goal
    (~/pick_object), the grasp used, its quality and how many were generated and tried."""
    grasp = getattr(result, "grasp", None) or {}
    out = {f"grasp_{k}": grasp[k] for k in ("object", "rank", "quality", "opposition", "tried", "accepted")
           if k in grasp}
    if not getattr(result, "attached_object", None):
        return out
    out.update({"attached_object": result.attached_object, "contact_count": len(result.contacts),
                "contact_fingers": [c["finger"] for c in result.contacts]})
    for i, c in enumerate(result.contacts):
        out[f"contact_{i}_link"] = c["link"]
        out[f"contact_{i}_distance"] = float(c["distance"])
        if c.get("point") is not None:
            out[f"contact_{i}_point"] = [float(v) for v in c["point"]]
    return out


def attached_markers(system, result, frame_id="world", stamp=None, count: int = 6) -> list:
    """Markers of the held object at `count` poses from the grasp to the end of the path."""
    poses = object_poses(system, result) if result is not None and result.success else None
    if poses is None:
        return []
    att = result.attachment
    obstacle = next((o for o in system.scene.obstacles if o.name == att["object"]), None)
    if obstacle is None:
        return []
    at = np.unique(np.linspace(att["from_index"], len(poses) - 1, count).round().astype(int))
    carried = Scene(name="attached_object", obstacles=[dataclasses.replace(obstacle, pose=poses[i],
                                                                           name=f"{obstacle.name}@{i}") for i in at])
    markers = obstacle_markers(carried, frame_id, stamp)
    for k, m in enumerate(markers):
        m.ns, m.id = "attached_object", k
        m.color.r, m.color.g, m.color.b = 1.0, 0.55, 0.1
        m.color.a = float(0.3 + 0.7 * (k + 1) / len(markers))
    return markers


def place_pose_parameter(msg, frames) -> list:
    """The `place_pose` parameter value [x, y, z, qx, qy, qz, qw] (world frame) of a
    geometry_msgs/PoseStamped ~/place_pose (the object's pose); ValueError naming the field."""
    pose = pose_stamped_to_world(msg, frames, "place_pose")
    return [float(v) for v in pose[:3, 3]] + [float(v) for v in quaternion_xyzw(pose)]


def set_place_pose(node, msg) -> str:
    """Set the node's `place_pose` parameter from a ~/place_pose message (the schema's checks
    run as for any parameter set); the log line, or ValueError naming what is wrong."""
    value = place_pose_parameter(msg, node.frames())
    done = node.set_parameters([Parameter("place_pose", Parameter.Type.DOUBLE_ARRAY, value)])[0]
    if not done.successful:
        raise ValueError(done.reason)
    return f"place pose set to {[round(v, 4) for v in value]}: the next picks put the object there"
