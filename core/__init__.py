"""Domino Grid core: camera models, grid finding, calibration and planning.

Pure Python + numpy / scipy / OpenCV. Nothing in this package may import Blender
modules (bpy, bmesh, mathutils, gpu, bpy_extras); ``tests/core/test_layering.py``
enforces it.
"""
