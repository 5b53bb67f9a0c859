"""Headless smoke of the installed extension: install the built linux zip into an isolated Blender
user folder, enable it, create a Blender camera from a known Tsai model with the add-on's bridge,
check it against Blender's own projection, and save OUT/smoke.blend.

Usage: .venv/bin/python tools/smoke.py OUT_DIR
"""

import os
import pathlib
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]
out_dir = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ROOT / "out" / "smoke").resolve()
out_dir.mkdir(parents=True, exist_ok=True)
user = pathlib.Path(tempfile.mkdtemp(prefix="domino_smoke_"))
for key, sub in [
    ("HOME", "home"),
    ("BLENDER_USER_RESOURCES", "res"),
    ("BLENDER_USER_CONFIG", "res/config"),
    ("BLENDER_USER_SCRIPTS", "res/scripts"),
    ("BLENDER_USER_EXTENSIONS", "res/extensions"),
    ("BLENDER_USER_DATAFILES", "res/datafiles"),
]:
    (user / sub).mkdir(parents=True, exist_ok=True)
    os.environ[key] = str(user / sub)

import bpy  # noqa: E402
import numpy as np  # noqa: E402
from bpy_extras.object_utils import world_to_camera_view  # noqa: E402
from mathutils import Vector  # noqa: E402

zip_path = sorted((ROOT / "dist").glob("domino_grid-*-linux_x64.zip"))[-1]
bpy.ops.extensions.package_install_files(filepath=str(zip_path), repo="user_default", enable_on_install=True)
MODULE = "bl_ext.user_default.domino_grid"
if MODULE not in bpy.context.preferences.addons:
    sys.exit(f"smoke: {zip_path.name} did not enable")
addon = sys.modules[MODULE]
import importlib  # noqa: E402

cams = importlib.import_module(MODULE + ".bridge.cameras")
syn = importlib.import_module(MODULE + ".core.synthetic")
bpy.ops.wm.read_homefile(use_empty=True)
cam = syn.oblique_camera_looking_at(
    [0, 0, 0],
    distance_m=4.5,
    elevation_deg=45,
    azimuth_deg=-60,
    f_mm=6.0,
    principal_point_px=(322.4, 236.1),
    kappa1_per_mm2=0.004,
)
obj = cams.create_camera(cam, "cam00", bpy.context.scene)
bpy.context.view_layer.update()
pts = np.array([[x, y, 0.0] for x in (-0.5, 0, 0.5) for y in (-0.4, 0, 0.4)])
W, H = cam.image_size_wh
bl = np.array([world_to_camera_view(bpy.context.scene, obj, Vector(p))[:2] for p in pts])
uv_bl = np.column_stack([bl[:, 0] * W - 0.5, (1 - bl[:, 1]) * H - 0.5])
err = np.abs(uv_bl - cam.replace(kappa1_per_mm2=0.0).project(pts)).max()
bpy.ops.wm.save_as_mainfile(filepath=str(out_dir / "smoke.blend"))
print(
    f"smoke: {zip_path.name} installed and enabled (Blender {bpy.app.version_string}); camera 'cam00' "
    f"created from a known model; Blender vs core projection max {err:.2e} px; saved {out_dir / 'smoke.blend'}"
)
sys.exit(0 if err < 0.01 else 1)
