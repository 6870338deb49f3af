# SPDX-License-Identifier: BSD-3-Clause
"""`hand-arm-plan bench viewer`: plans per second with no viewer, with the live viewer serving and
nobody watching, and with a headless Chromium watching it play (what the node's viewer_port costs)."""
from __future__ import annotations

import os
import shutil
import socket
import tempfile
import time

# A headless Chromium as the benchmark and the browser tests run it: software GL for WebGL, and
# nothing that reaches out to the network.
BROWSER_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader", "--enable-unsafe-swiftshader",
                "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update",
                "--disable-sync"]


def chromium_path() -> str | None:
    """Debian's Chromium (apt-get install chromium), or None."""
    return shutil.which("chromium") or shutil.which("chromium-browser")


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of process pid (Linux /proc; nan elsewhere)."""
    try:
        fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return float("nan")


def _plans(planner, start, goal, runs, live=None) -> tuple:
    """Seeded plans 0..runs-1, each posted to `live` as the node does: (plans per second, this
    process's CPU seconds per plan, the viewer process's CPU seconds per plan or None)."""
    from hand_arm_planning.method.timed_plan import plan_and_time

    viewer_cpu = _cpu_seconds(live._process.pid) if live is not None else None
    t0, c0 = time.perf_counter(), time.process_time()
    for seed in range(runs):
        if live is not None:
            live.show_request(goal)
        timed = plan_and_time(planner, start, goal, seed=seed)
        if not timed.success:
            raise RuntimeError(f"seed {seed}: {timed.result.message}")
        if live is not None:
            live.show_result(timed.result, timed.trajectory)
    if live is not None:
        live.state()  # everything drawn
        viewer_cpu = (_cpu_seconds(live._process.pid) - viewer_cpu) / runs
    return runs / (time.perf_counter() - t0), (time.process_time() - c0) / runs, viewer_cpu


def viewer_figures(runs: int = 20, scene=None) -> dict:
    """{'no_viewer', 'viewer_no_client', 'viewer_browser' (None without Chromium/playwright),
    'no_viewer_again'}: (plans/s, CPU s/plan) each."""
    from hand_arm_planning.method.planner import HandArmPlanner, PlannerConfig
    from hand_arm_planning.robot.system import load_system
    from hand_arm_planning.viewer.live import LiveViewer

    system = load_system(scene=scene)
    planner = HandArmPlanner(system, PlannerConfig.from_yaml())
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    _plans(planner, start, goal, 2)  # warm-up: compiled kernels, caches
    out = {"runs": runs, "no_viewer": _plans(planner, start, goal, runs)}
    live = LiveViewer((None, scene, None), port=free_port())
    try:
        out["viewer_no_client"] = _plans(planner, start, goal, runs, live)
        out["viewer_browser"] = None
        chromium = chromium_path()
        try:
            from playwright.sync_api import sync_playwright
        except ImportError:
            chromium = None
        if chromium:
            with sync_playwright() as p, tempfile.TemporaryDirectory() as profile:
                browser = p.chromium.launch_persistent_context(profile, executable_path=chromium, headless=True,
                                                               args=BROWSER_ARGS)
                try:
                    page = browser.new_page()
                    page.goto(live.url, wait_until="load", timeout=60_000)
                    deadline = time.monotonic() + 60
                    while live.state()["clients"] == 0 and time.monotonic() < deadline:
                        time.sleep(0.1)
                    time.sleep(2)
                    out["viewer_browser"] = _plans(planner, start, goal, runs, live)
                finally:
                    browser.close()
        out["no_viewer_again"] = _plans(planner, start, goal, runs)
    finally:
        live.close()
    return out


def cmd_bench_viewer(args) -> int:
    f = viewer_figures(args.runs, args.scene)
    print(f"{f['runs']} seeded plans per case: plans/s; CPU ms per plan of the planning process and of the "
          "viewer's process (the browser is a third)")
    for key, label in (("no_viewer", "no viewer"), ("viewer_no_client", "viewer serving, no client"),
                       ("viewer_browser", "viewer + headless Chromium playing"),
                       ("no_viewer_again", "no viewer again")):
        value = f[key]
        text = "skipped (no Chromium or playwright)" if value is None else \
            f"{value[0]:6.2f} plans/s  planner {1000 * value[1]:6.1f} CPU ms/plan" + (
                "" if value[2] is None else f"  viewer {1000 * value[2]:6.1f} CPU ms/plan")
        print(f"  {label:<36} {text}")
    return 0


def add_viewer_command(bsub) -> None:
    p = bsub.add_parser("viewer", help="plans per second with and without the live viewer open",
                        description=__doc__.split("`: ", 1)[1])
    p.add_argument("--runs", type=int, default=20, help="seeded plans per case (default 20)")
    p.add_argument("--scene", help="scene YAML (default: two_cans)")
    p.set_defaults(func=cmd_bench_viewer)
