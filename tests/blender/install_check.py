"""Install the built extension zip into a fresh, isolated Blender user folder and use it.

Run by test_extension_install.py with a *bare* venv's Python (bpy + numpy, no cv2/scipy), so the
imports below can only succeed from the wheels the extension bundles. Prints one JSON line.
Usage: python install_check.py ZIP USER_DIR
"""

import json
import os
import sys

zip_path, user_dir = os.path.abspath(sys.argv[1]), sys.argv[2]
for key, sub in [
    ("HOME", "home"),
    ("BLENDER_USER_RESOURCES", "res"),
    ("BLENDER_USER_CONFIG", "res/config"),
    ("BLENDER_USER_SCRIPTS", "res/scripts"),
    ("BLENDER_USER_EXTENSIONS", "res/extensions"),
    ("BLENDER_USER_DATAFILES", "res/datafiles"),
]:
    os.makedirs(os.path.join(user_dir, sub), exist_ok=True)
    os.environ[key] = os.path.join(user_dir, sub)

import bpy  # noqa: E402

MODULE = "bl_ext.user_default.domino_grid"
out = {"blender": list(bpy.app.version), "python": list(sys.version_info[:2])}
for name in ("cv2", "scipy"):
    try:
        __import__(name)
        out[f"{name}_before_install"] = True
    except ImportError:
        out[f"{name}_before_install"] = False
result = bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
out["operator"] = sorted(result)
out["enabled"] = MODULE in bpy.context.preferences.addons
import cv2  # noqa: E402
import scipy  # noqa: E402
import scipy.optimize  # noqa: E402

ext_root = os.environ["BLENDER_USER_EXTENSIONS"]
out["cv2_version"], out["cv2_file"] = cv2.__version__, cv2.__file__
out["scipy_version"], out["scipy_file"] = scipy.__version__, scipy.__file__
out["from_extension"] = all(
    os.path.realpath(f).startswith(os.path.realpath(ext_root)) for f in (cv2.__file__, scipy.__file__)
)
# the bundled wheels actually work: an OpenCV call and a scipy solve
import numpy as np  # noqa: E402

img = np.zeros((60, 80), np.uint8)
img[20:40, 30:50] = 255
n, _, stats, cents = cv2.connectedComponentsWithStats(img)
out["cv2_ok"] = bool(n == 2 and np.allclose(cents[1], [39.5, 29.5]))
sol = scipy.optimize.least_squares(lambda x: x - 3.0, x0=[0.0])
out["scipy_ok"] = bool(abs(sol.x[0] - 3.0) < 1e-9)
mod = sys.modules.get(MODULE)
out["cli_help"] = mod.cli.main(["--help"]) if mod is not None else None
out["domino_ops"] = hasattr(bpy.types, "DOMINO_OT_add_planned_camera")
print("RESULT " + json.dumps(out))
