"""Make the README pictures (docs/img/) from a demo output folder, headless.

Usage: .venv/bin/python tools/make_readme_pictures.py out/demo
It writes: a rendered calibration photo, its grid-finder preview, a crew sheet, the report's
floor map, and an overview of calibrated.blend rendered from above (Cycles, no GPU).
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


def main(demo_dir: str) -> None:
    d = pathlib.Path(demo_dir)
    from domino_grid.core.detect.grid_finder import find_grid, load_image
    from domino_grid.core.detect.grid_preview import draw_detection
    from domino_grid.core.io.survey import load_survey

    survey = load_survey(d / "survey.json")
    cam = survey.cameras[len(survey.cameras) // 2]
    photo = load_image(cam.image_path)
    _save("photo.png", photo, 480)
    _save("grid_found.png", draw_detection(photo, find_grid(photo, cam.grid.rows, cam.grid.cols)), 480)
    sheets = sorted((d / "plan" / "crew_sheets").glob("*.png"))
    _save("crew_sheet.png", cv2.imread(str(sheets[min(3, len(sheets) - 1)])), 720)
    _save("floor_map.png", cv2.imread(str(d / "report_files" / "floor_map.png")), 720)
    import bpy

    from domino_grid.bridge import render

    bpy.ops.wm.open_mainfile(filepath=str(d / "calibrated.blend"))
    prev = render.render_preview_png(bpy.context.scene, str(d / "overview.png"), view="oblique", resolution_px=900)
    _save("calibrated_blend.png", cv2.imread(prev.path), 720)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else str(ROOT / "out" / "demo"))
