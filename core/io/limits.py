"""Every limit Domino Grid enforces on its inputs and outputs, in one place (docs/promises.md).

Inputs past a limit are refused by name (exit 2) before any work, or, for one photo, fail that
camera only. The values are far beyond any real survey; they exist so that a hostile or broken
file gets one line, not a hang, a memory blow-up or a traceback. No imports: the command line
checks its flags with these before loading anything heavy.
"""

# ---------------------------------------------------------------- JSON files (site, survey, plan, result)
#: Largest JSON file read, bytes.
MAX_JSON_BYTES = 256 * 1024 * 1024
#: Deepest nesting of arrays and objects (our formats need 5).
MAX_JSON_DEPTH = 64

# ---------------------------------------------------------------- survey and site values
#: Range of a dot localisation std (px), ``sigma_px`` or ``--sigma-px``: a thousandth of a pixel
#: (a perfect synthetic image) to a hundred pixels (no grid finder is that bad).
SIGMA_PX_MIN, SIGMA_PX_MAX = 1e-3, 100.0
#: Largest grid side and dot count a survey camera (or ``find-grid``) may ask for.
MAX_GRID_SIDE = 1000
MAX_GRID_DOTS = 100_000
#: Largest image side (px) a survey or site camera may declare (OpenCV's own limit is 2^20).
MAX_CAMERA_SIDE_PX = 1 << 20
#: Most floor vertices and wall segments of a site.
MAX_POLYGON_VERTICES = 100_000

# ---------------------------------------------------------------- photos
#: Largest photo file read, bytes (a 16-bit RGB TIFF of MAX_IMAGE_PIXELS is about this size).
MAX_IMAGE_FILE_BYTES = 1 << 30
#: Largest photo decoded, pixels (e.g. 16384 x 12288); about 0.6 GB as 8-bit BGR.
MAX_IMAGE_PIXELS = 200_000_000
#: Largest photo width or height, pixels.
MAX_IMAGE_SIDE_PX = 65535

# ---------------------------------------------------------------- output paths
#: Longest file or folder name, bytes (Linux, macOS and Windows alike).
NAME_MAX_BYTES = 255
#: Longest path, bytes: POSIX PATH_MAX (Windows' 260 applies there: core.io.outputs).
PATH_MAX_BYTES = 4095
#: Blender's FILE_MAX: the longest .blend or image path it stores, bytes.
BLENDER_PATH_MAX_BYTES = 1023
#: Longest file name stem made from a user's name (camera, placement, survey stem).
MAX_STEM_CHARS = 64
