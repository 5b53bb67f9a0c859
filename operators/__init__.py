"""Thin Blender actions: read props -> core call -> bridge write -> report.

Each module has a ``classes`` tuple; ``OPERATOR_MODULES`` lists them in registration order.
"""
from . import calibrate, cameras

OPERATOR_MODULES = (cameras, calibrate)
