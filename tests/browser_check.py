"""Open a standalone Meshcat replay in headless Chromium and report what it drew.

Run by tests/test_visualization.py in a subprocess under a timeout:
``python browser_check.py CHROMIUM HTML_FILE OUT_DIR`` prints one JSON line
with the number of meshes in the scene graph and two screenshot paths
(animation at t = 0 and at its end).
"""

import json
import sys
import tempfile
from pathlib import Path

from playwright.sync_api import sync_playwright

FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def main(chromium: str, html: str, out: str) -> None:
    shots = [str(Path(out) / "start.png"), str(Path(out) / "end.png")]
    with tempfile.TemporaryDirectory() as profile, sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            profile,
            executable_path=chromium,
            headless=True,
            args=FLAGS,
            viewport={"width": 800, "height": 600},
            timeout=60_000,
        )
        try:
            page = context.new_page()
            page.set_default_timeout(60_000)
            page.goto(Path(html).resolve().as_uri())
            page.wait_for_function(
                "typeof viewer !== 'undefined' && viewer.animator.duration > 0"
            )
            meshes = page.evaluate(
                "() => { let n = 0; viewer.scene.traverse(o => { if (o.isMesh) n++; });"
                " return n; }"
            )
            duration = page.evaluate("() => viewer.animator.duration")
            # the replay is saved paused: activate its actions, then scrub
            page.evaluate("() => { viewer.animator.play(); viewer.animator.pause(); }")
            for shot, time in zip(shots, (0.0, duration)):
                page.evaluate(f"() => viewer.animator.seek({time})")
                page.wait_for_timeout(500)
                page.screenshot(path=shot)
        finally:
            context.close()
    print(json.dumps({"meshes": meshes, "duration": duration, "screenshots": shots}))


if __name__ == "__main__":
    main(*sys.argv[1:4])
