"""Planning for cameras that are not aimed exactly as planned (``PlanOptions.aim_tolerance_deg``,
``plan --aim-tolerance-deg``): the margin bound holds for a turned pinhole, and a plan made with a
tolerance stays valid (every grid complete, no stray dot in view) for every camera turned by up to it."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from domino_grid.core.plan.leapfrog import PlanOptions, plan_site, validate_plan
from domino_grid.core.plan.leapfrog.options import aim_shift_px
from domino_grid.core.sim.planning_sites import room_site
from domino_grid.core.sim.sample_site import compact_site


def _turned(site, name, axis_cam, deg):
    """The site with camera ``name`` turned by ``deg`` about ``axis_cam`` (its own x = right, y = down, z =
    forward): pan and tilt turn the look-at point about the centre, the z part is roll."""
    out = []
    for c in site.cameras:
        if c.name == name:
            R = c.to_camera().R_cam_world  # world -> camera
            turn = Rotation.from_rotvec(np.asarray(axis_cam, float) * math.radians(deg))
            p = np.asarray(c.position_m, float)
            d_cam = R @ (np.asarray(c.look_at_m, float) - p)
            look = p + R.T @ turn.apply(d_cam)
            c = dataclasses.replace(c, look_at_m=tuple(look), roll_deg=c.roll_deg + axis_cam[2] * deg)
        out.append(c)
    return dataclasses.replace(site, cameras=tuple(out))


def test_aim_shift_bounds_the_image_motion_of_a_turned_pinhole():
    cam = compact_site(4).cameras[0].to_camera()
    (w, h), (cx, cy), f = cam.image_size_wh, cam.principal_point_px, cam.fy_px
    uv = np.array([[u, v] for u in np.linspace(-0.5, w - 0.5, 9) for v in np.linspace(-0.5, h - 0.5, 7)])
    rays = np.column_stack([(uv[:, 0] - cx) / f, (uv[:, 1] - cy) / f, np.ones(len(uv))])
    rng = np.random.default_rng(3)
    for tol_deg in (0.5, 1.0, 3.0):
        worst = 0.0
        for axis in rng.normal(size=(400, 3)):
            r = Rotation.from_rotvec(axis / np.linalg.norm(axis) * math.radians(tol_deg)).apply(rays)
            moved = np.column_stack([cx + f * r[:, 0] / r[:, 2], cy + f * r[:, 1] / r[:, 2]])
            worst = max(worst, float(np.max(np.linalg.norm(moved - uv, axis=1))))
        bound = aim_shift_px(cam, tol_deg)
        assert worst <= bound <= 1.05 * worst, (tol_deg, worst, bound)  # a bound, and a tight one
    assert aim_shift_px(cam, 0.0) == 0.0


def test_a_plan_with_an_aim_tolerance_survives_every_camera_turned_by_it():
    site = room_site(1)  # 8 cameras on the walls of a room, views overlapping
    tol = 1.0
    # the corners move most under a diagonal turn; roll turns the image about its centre
    axes = [(s / math.sqrt(2), t / math.sqrt(2), 0) for s in (1, -1) for t in (1, -1)] + [(0, 0, 1), (0, 0, -1)]

    def broken(plan, *, first: bool = False):
        out = set()
        for c in site.cameras:
            for a in axes:
                if any(p.startswith(c.name + ":") for p in validate_plan(_turned(site, c.name, a, tol), plan)):
                    out.add((c.name, a))
                    if first:
                        return out
        return out

    plain = plan_site(site)
    robust = plan_site(site, PlanOptions(aim_tolerance_deg=tol))
    assert not validate_plan(site, robust, PlanOptions(aim_tolerance_deg=tol)) and not validate_plan(site, robust)
    assert len(robust.cameras) == len(site.cameras)
    assert broken(plain, first=True)  # the default plan keeps grids 8 px from the border: a degree breaks some
    assert not broken(robust)


def test_aim_tolerance_is_checked():
    with pytest.raises(ValueError, match="aim_tolerance_deg"):
        PlanOptions(aim_tolerance_deg=-1.0)
    with pytest.raises(ValueError, match="aim_tolerance_deg"):
        PlanOptions(aim_tolerance_deg=float("nan"))
