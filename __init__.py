# SPDX-License-Identifier: GPL-3.0-or-later
"""Domino Grid: plan and calibrate camera networks with domino dot-grid targets.

This file only registers the add-on. No top-level ``import bpy``: ``core/`` stays importable
in plain Python (``python -m domino_grid``, tests, other tools).
"""


def register() -> None:
    from . import registration

    registration.register()


def unregister() -> None:
    from . import registration

    registration.unregister()
