"""Open standalone Meshcat pages in headless Chromium and report what they drew.

Run by tests/test_visualization.py in a subprocess under a timeout:
``python browser_check.py CHROMIUM OUT_DIR SPEC`` where SPEC is a JSON list of
``{"html": path, "nodes": [scene paths], "hide": {name: [scene paths]}}``.
Prints one JSON line: per page, the number of meshes, the animation's
duration, the legend's text, the 3D view's size in px, every request the page
tried beyond its own file (none are served), a screenshot as loaded (before
Play), where each node's origin projects with the page's own camera
(normalised device coordinates, inside the view when both are in [-1, 1]),
for pages with an animation screenshots at its start and end after Play, and
for each ``hide`` entry a screenshot at the end with those nodes hidden.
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

PROJECT = """paths => {
    const THREE = MeshCat.THREE;
    viewer.render();
    return paths.map(path => {
        const node = viewer.scene_tree.find(path.split("/").filter(s => s.length));
        const point = new THREE.Vector3();
        node.object.getWorldPosition(point);
        return point.project(viewer.camera).toArray();
    });
}"""

SET_VISIBLE = """([paths, visible]) => {
    for (const path of paths) {
        const node = viewer.scene_tree.find(path.split("/").filter(s => s.length));
        node.object.visible = visible;
    }
    viewer.set_dirty();
}"""

COUNT_MESHES = (
    "() => { let n = 0; viewer.scene.traverse(o => { if (o.isMesh) n++; }); return n; }"
)

LEGEND = """() => {
    const legend = document.getElementById("robust-ctrl-legend");
    return legend === null ? null : legend.innerText;
}"""

VIEW_SIZE = """() => {
    const canvas = viewer.renderer.domElement;
    const box = canvas.getBoundingClientRect();
    return [box.left, box.top, box.width, box.height];
}"""


def check_page(page, html: Path, spec: dict, out: Path, requests: list) -> dict:
    requests.clear()
    page.goto(html.resolve().as_uri())
    page.wait_for_function("typeof viewer !== 'undefined'")
    page.wait_for_timeout(1000)
    report = {
        "meshes": page.evaluate(COUNT_MESHES),
        "duration": page.evaluate("() => viewer.animator.duration"),
        "legend": page.evaluate(LEGEND),
        "view": page.evaluate(VIEW_SIZE),
        "loaded": str(out / f"{html.stem}_loaded.png"),
    }
    page.screenshot(path=report["loaded"])
    report["projections"] = page.evaluate(PROJECT, spec.get("nodes", []))
    if report["duration"] > 0:
        # the replay is saved paused: activate its actions, then scrub
        page.evaluate("() => { viewer.animator.play(); viewer.animator.pause(); }")
        shots = []
        for name, time in (("start", 0.0), ("end", report["duration"])):
            page.evaluate(f"() => viewer.animator.seek({time})")
            page.wait_for_timeout(500)
            shots.append(str(out / f"{html.stem}_{name}.png"))
            page.screenshot(path=shots[-1])
        report["start"], report["end"] = shots
    report["hidden"] = {}
    for name, paths in spec.get("hide", {}).items():
        page.evaluate(SET_VISIBLE, [paths, False])
        page.wait_for_timeout(300)
        shot = str(out / f"{html.stem}_without_{name}.png")
        page.screenshot(path=shot)
        report["hidden"][name] = shot
        page.evaluate(SET_VISIBLE, [paths, True])
        page.wait_for_timeout(300)
    report["requests"] = list(requests)
    return report


def main(chromium: str, out: str, spec: str) -> None:
    pages = json.loads(spec)
    requests: list[str] = []

    def offline(route):
        # a page's own file and its inline data: anything else would need a
        # network the replay must not need
        url = route.request.url
        if url.startswith(("file:", "data:")):
            route.continue_()
        else:
            requests.append(url)
            route.abort()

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
            context.route("**/*", offline)
            page = context.new_page()
            page.set_default_timeout(60_000)
            reports = [
                check_page(page, Path(item["html"]), item, Path(out), requests)
                for item in pages
            ]
        finally:
            context.close()
    print(json.dumps(reports))


if __name__ == "__main__":
    main(*sys.argv[1:4])
