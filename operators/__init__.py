"""Thin Blender actions: read props -> core call -> bridge write -> report.

Each module has a ``classes`` tuple; ``OPERATOR_MODULES`` lists them in registration order.
"""

from . import calibrate, cameras, grid, inspect, plan, site

OPERATOR_MODULES = (site, cameras, plan, grid, calibrate, inspect)
