# SPDX-License-Identifier: BSD-3-Clause
"""The node's viewer (parameter viewer_port) over real DDS: the installed planner_node serves the
page of its live state; its last plan and a world change by ~/obstacles reach a real browser;
a taken port stops the start-up with a reason."""
import urllib.request

import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("viser", reason="the viewer needs viser: pip install -e '.[viewer]' (make setup does)")

import ros_helpers as rh  # noqa: E402  (test/ is on sys.path under pytest)

rh.isolate_dds()

from viewer_browser import CHROMIUM, NO_CHROMIUM, client_scene_tree, free_port, launch  # noqa: E402

SEED, WAIT = rh.SEED, rh.WAIT
ready, expect_result, ros_node, goal_msg = rh.ready, rh.expect_result, rh.ros_node, rh.goal_msg


def sphere_markers():
    """~/obstacles: one sphere far from the robot's motion (perception/7 in the node's world)."""
    from visualization_msgs.msg import Marker, MarkerArray

    m = Marker()
    m.header.frame_id = "world"
    m.ns, m.id, m.type, m.action = "perception", 7, Marker.SPHERE, Marker.ADD
    m.pose.position.x, m.pose.position.y, m.pose.position.z = -1.5, -1.5, 0.3
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = 0.1
    return MarkerArray(markers=[m])


def test_node_serves_its_live_state(ros_node, system, tmp_path):
    port = free_port()
    # plain lighting: software WebGL would spend 4-5 s of the page's main thread on the environment map
    proc, client = ros_node(params={"seed": SEED, "viewer_port": port, "viewer_lighting": "plain"})
    ready(proc, client)
    url = f"http://127.0.0.1:{port}"
    assert f"viewer: the live state at {url}" in proc.output
    assert b"<html" in urllib.request.urlopen(url + "/", timeout=10).read().lower()[:200]
    # a second node on the same port: refused at start-up, naming the parameter
    other, _ = ros_node(params={"viewer_port": port}, client=False, expect_exit=True)
    assert other.wait(WAIT) == 2 and "viewer_port" in other.output and "in use" in other.output, other.output
    from visualization_msgs.msg import MarkerArray

    obstacles = client.node.create_publisher(MarkerArray, "hand_arm_planner/obstacles", 10)
    assert rh.wait_until(lambda: obstacles.get_subscription_count() > 0, WAIT)
    obstacles.publish(sphere_markers())
    expect_result(client, 0, True, "obstacles: 1 added")
    client.publish_goal(goal_msg(system.model.joint_names, system.scene.configuration("goal")))
    expect_result(client, 1, True, "ok")
    if CHROMIUM is None:
        pytest.skip(NO_CHROMIUM)
    playwright = pytest.importorskip("playwright.sync_api")
    with playwright.sync_playwright() as p:
        # a small window: the page is drawn by software GL (swiftshader), each frame's cost grows
        # with its pixels, and every browser action waits for the page's busy main thread
        browser = launch(p, tmp_path / "profile", viewport={"width": 800, "height": 500})
        try:
            page = browser.new_page()
            page.goto(url, wait_until="load", timeout=60_000)
            page.get_by_text("the node's last plan").wait_for(timeout=60_000)  # the plan, with playback
            assert page.get_by_role("button", name="Pause").count() == 1  # playing in a loop
            # paused, the page redraws less while we read it; dispatched, not clicked: a click first
            # waits for the button to stand still over two animation frames, slow while it plays
            page.get_by_role("button", name="Pause").dispatch_event("click")
            page.get_by_role("button", name="Play").wait_for()
            names = client_scene_tree(page, ("/world", "/world/obstacles", "/world/obstacles/perception", "/plan"))
            world = {f"/world/obstacles/{o.name}" for o in system.scene.obstacles} | {"/world/obstacles/perception/7"}
            assert world <= names and "/plan/palm_path" in names, sorted(names)
        finally:
            browser.close()
    assert proc.alive()
