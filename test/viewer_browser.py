# SPDX-License-Identifier: BSD-3-Clause
"""Helpers for the viewer's browser tests: Debian's Chromium driven by playwright, and the scene
tree as the page's client holds it (viser's "Scene tree" panel, rows named by data-scene-node)."""
from __future__ import annotations

import time

from hand_arm_planning.viewer.bench import BROWSER_ARGS, chromium_path, free_port  # noqa: F401 (re-exported)

CHROMIUM = chromium_path()
NO_CHROMIUM = ("no Chromium: install it with `apt-get update && apt-get install -y chromium` (Debian) to run the "
               "browser test")


# The page's render loop at about 8 frames a second instead of 60: software GL (swiftshader) draws
# every frame on the CPU, and at 60 a second the page took one of the 2 cores for the whole test,
# with every browser action waiting for its busy main thread. The page is otherwise unchanged: it
# draws, takes input and follows the server; the tests read its scene tree and its pixels.
SLOW_FRAMES = """
(() => {
  const frame = window.requestAnimationFrame.bind(window);
  const cancel = window.cancelAnimationFrame.bind(window);
  const pending = new Map();
  let next = 1;
  window.requestAnimationFrame = (callback) => {
    const id = next++;
    const entry = {frame: 0};
    entry.timer = setTimeout(() => {
      entry.frame = frame((time) => { pending.delete(id); callback(time); });
    }, 120);
    pending.set(id, entry);
    return id;
  };
  window.cancelAnimationFrame = (id) => {
    const entry = pending.get(id);
    if (!entry) return;
    clearTimeout(entry.timer);
    if (entry.frame) cancel(entry.frame);
    pending.delete(id);
  };
})();
"""


def launch(playwright, profile, **kwargs):
    """A persistent context (a fresh profile folder: playwright refuses --user-data-dir); every
    action may take 90 s (software GL on a loaded machine)."""
    context = playwright.chromium.launch_persistent_context(str(profile), executable_path=CHROMIUM, headless=True,
                                                            args=BROWSER_ARGS, **kwargs)
    context.set_default_timeout(90_000)
    context.add_init_script(SLOW_FRAMES)
    return context


def client_scene_tree(page, expand=("/robot", "/world", "/world/obstacles"), timeout=90.0) -> set[str]:
    """The scene node names the page's client has: opens the panel's configuration view, expands
    the rows `expand` (in order), reads every row's data-scene-node, and returns to the GUI.
    The clicks are dispatched to the elements once they are there: playwright's click first waits
    for an element to stand still over two animation frames, and with software GL drawing a
    moving robot a frame can take a second."""
    page.locator("svg.tabler-icon-adjustments").first.dispatch_event("click")
    page.get_by_text("Scene tree").wait_for(timeout=timeout * 1000)
    for name in expand:
        row = page.locator(f'[data-scene-node="{name}"]').first
        row.wait_for(timeout=timeout * 1000)
        row.dispatch_event("click")
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not page.locator(f'[data-scene-node^="{name}/"]').count():
            time.sleep(0.1)
    names = set(page.eval_on_selector_all("[data-scene-node]", "rows => rows.map(r => r.dataset.sceneNode)"))
    page.locator("svg.tabler-icon-arrow-back").first.dispatch_event("click")  # the same button, now "Return to GUI"
    return names


def steady_screenshot(page, path, timeout: float = 30.0, every: float = 0.5) -> None:
    """A screenshot once the picture has stopped changing (two in a row within 0.1 % of their
    pixels), or the last one after `timeout` s: software GL draws a new scene over a few frames."""
    import io

    import numpy as np
    from PIL import Image

    def shot():
        return np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB"), int)

    last, deadline = shot(), time.monotonic() + timeout
    while time.monotonic() < deadline:
        time.sleep(every)
        now = shot()
        steady = np.mean(np.abs(now - last).sum(axis=2) > 30) < 0.001
        last = now
        if steady:
            break
    Image.fromarray(last.astype(np.uint8)).save(path)
