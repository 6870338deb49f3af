# SPDX-License-Identifier: BSD-3-Clause
"""The node's viewer (parameter viewer_port) over real DDS: the installed planner_node serves the
page of its live state; its last plan reaches a real browser; a taken port stops the start-up
with a reason."""
import shutil
import socket
import time
import urllib.request

import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("viser", reason="the viewer needs viser: pip install -e '.[viewer]' (make setup does)")

import ros_helpers as rh  # noqa: E402  (test/ is on sys.path under pytest)

rh.isolate_dds()

SEED, WAIT = rh.SEED, rh.WAIT
ready, expect_result, ros_node, goal_msg = rh.ready, rh.expect_result, rh.ros_node, rh.goal_msg
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_node_serves_its_live_state(ros_node, system, tmp_path):
    port = free_port()
    proc, client = ros_node(params={"seed": SEED, "viewer_port": port})
    ready(proc, client)
    url = f"http://127.0.0.1:{port}"
    assert f"viewer: the live state at {url}" in proc.output
    assert b"<html" in urllib.request.urlopen(url + "/", timeout=10).read().lower()[:200]
    # a second node on the same port: refused at start-up, naming the parameter
    other, _ = ros_node(params={"viewer_port": port}, client=False, expect_exit=True)
    assert other.wait(WAIT) == 2 and "viewer_port" in other.output and "in use" in other.output, other.output
    client.publish_goal(goal_msg(system.model.joint_names, system.scene.configuration("goal")))
    expect_result(client, 0, True, "ok")
    if CHROMIUM is None:
        pytest.skip("no Chromium for the browser half: apt-get update && apt-get install -y chromium")
    playwright = pytest.importorskip("playwright.sync_api")
    with playwright.sync_playwright() as p:
        browser = p.chromium.launch_persistent_context(
            str(tmp_path / "profile"), executable_path=CHROMIUM, headless=True,
            args=["--headless", "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader",
                  "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"])
        try:
            page = browser.new_page()
            page.goto(url, wait_until="load", timeout=60_000)
            page.get_by_text("the node's last plan").wait_for(timeout=60_000)  # the plan, with playback
            assert page.get_by_role("button", name="Pause").count() == 1  # playing in a loop
            time.sleep(1)
        finally:
            browser.close()
    assert proc.alive()
