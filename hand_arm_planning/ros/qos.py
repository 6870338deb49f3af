# SPDX-License-Identifier: BSD-3-Clause
"""The node's QoS profiles (why each is what it is: docs/ros.md, "Interfaces")."""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# ~/trajectory, ~/markers, robot_description: the last one kept for late joiners.
LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
RESULTS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
GOALS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
# Service request queues: deep, so that a burst of callers is queued, not dropped by the
# middleware before a callback sees it (the default depth 10 lost requests); each queued
# ~/plan request is then answered, "busy" beyond the node's MAX_WAITING_PLAN_CALLS.
SERVICE_QUEUE_DEPTH = 1000
SERVICES = QoSProfile(depth=SERVICE_QUEUE_DEPTH, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE)
