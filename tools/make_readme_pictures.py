"""Make the README pictures (docs/img/) from a demo output folder, headless.

Usage: .venv/bin/python tools/make_readme_pictures.py out/demo
It writes: a rendered calibration photo, its grid-finder preview, a crew sheet, the report's
floor map and the residual figure of its first camera (decoded from report.html, where every figure
is embedded), the report's first screen in headless Chromium (when playwright and chromium are
installed: tools/setup_env.sh), and an overview of calibrated.blend rendered from above (Cycles, no GPU).
"""

import pathlib
import sys

import cv2

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT.parent))
IMG = ROOT / "docs" / "img"


def _save(name: str, img, width: int) -> None:
    h, w = img.shape[:2]
    if w > width:
        img = cv2.resize(img, (width, int(round(h * width / w))), interpolation=cv2.INTER_AREA)
    IMG.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(IMG / name), img, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    print(IMG / name)


def _telling_step(plan_dir: pathlib.Path, n: int) -> int:
    """A step that shows most of a crew sheet: tiles laid, a photo to take and a tile to survey."""
    import json

    plan = json.loads((plan_dir / "plan.json").read_text())
    surveyed = {p["id"] for p in json.loads((plan_dir / "survey.json").read_text())["placements"] if p["surveyed"]}
    for st in plan["steps"]:
        if st["cameras"] and any(m["placement"] in surveyed for m in st["moves"]):
            return min(st["step"], n - 1)
    return min(3, n - 1)


def _report_figures(path: pathlib.Path) -> dict:
    """{alt text: image} of the figures embedded in report.html."""
    import base64
    import re

    import numpy as np

    out = {}
    for src, alt in re.findall(r'<img src="data:image/[a-z]+;base64,([^"]+)" alt="([^"]*)"', path.read_text()):
        out[alt] = cv2.imdecode(np.frombuffer(base64.b64decode(src), np.uint8), cv2.IMREAD_COLOR)
    return out


def _report_screen(path: pathlib.Path) -> None:
    """The report's first screen (1400 x 900) in headless Chromium, as docs/img/report.png."""
    import tempfile

    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        print("playwright missing: docs/img/report.png not made (bash tools/setup_env.sh)")
        return
    args = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run"]
    args += ["--disable-background-networking", "--disable-component-update", "--disable-sync"]
    shot = pathlib.Path(tempfile.mkdtemp()) / "report.png"
    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            tempfile.mkdtemp(), executable_path="/usr/bin/chromium", args=args, headless=True
        )
        page = ctx.new_page()
        page.set_viewport_size({"width": 1400, "height": 900})
        page.goto(path.resolve().as_uri())
        page.screenshot(path=str(shot))
        ctx.close()
    _save("report.png", cv2.imread(str(shot)), 720)


def main(demo_dir: str) -> None:
    d = pathlib.Path(demo_dir)
    from domino_grid.core.detect.grid_finder import find_grid, load_image
    from domino_grid.core.detect.grid_preview import draw_detection
    from domino_grid.core.io.survey import load_survey

    survey = load_survey(d / "survey.json")
    shown = survey.photos[len(survey.photos) // 2]
    photo = load_image(shown.image_path)
    _save("photo.png", photo, 480)
    _save("grid_found.png", draw_detection(photo, find_grid(photo, shown.grid.rows, shown.grid.cols)), 480)
    sheets = sorted((d / "plan" / "crew_sheets").glob("*.png"))
    _save("crew_sheet.png", cv2.imread(str(sheets[_telling_step(d / "plan", len(sheets))])), 720)
    figs = _report_figures(d / "report.html")
    _save("floor_map.png", figs["floor map"], 720)
    _save("residuals.png", next(v for k, v in figs.items() if k.startswith("residuals of ")), 720)
    _report_screen(d / "report.html")
    import bpy

    from domino_grid.bridge import render

    bpy.ops.wm.open_mainfile(filepath=str(d / "calibrated.blend"))
    prev = render.render_preview_png(bpy.context.scene, str(d / "overview.png"), view="oblique", resolution_px=900)
    _save("calibrated_blend.png", cv2.imread(prev.path), 720)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else str(ROOT / "out" / "demo"))
