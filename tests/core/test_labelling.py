"""Labelling a symmetric grid without hints (core.calib.labelling): free poses and free boards need
no hint; photos tied through a fixed camera or a shared board are labelled consistently; a photo
tied to nothing and still ambiguous keeps the message naming its candidate positions.

Synthetic truth from core.sim.synthetic.rigs; the finder's order of some photos is turned by 180
degrees (what a finder may return), and the chosen labelling must undo exactly that turn.
"""

import numpy as np
import pytest

from domino_grid.core.calib.correspondences import grid_candidates, grid_symmetries
from domino_grid.core.calib.labelling import LabelItem, decide_labelling
from domino_grid.core.sim.synthetic import hand_held_views, stereo_rig_views

_TURN = dict(grid_symmetries(4, 3))["rotated 180 degrees"]


def _turned(uv, grid):
    """The finder's list when it walked the grid turned by 180 degrees: finder index k is dot _TURN[k]."""
    return np.asarray(uv)[_TURN[:, 0] * grid.cols + _TURN[:, 1]]


def _items(truth, turn: set, *, fixed=True, boards=True):
    items = []
    for ph in truth.photos:
        uv = _turned(ph.points_px, ph.grid) if ph.name in turn else ph.points_px
        cands = grid_candidates(
            ph.grid,
            uv,
            image_size_wh=ph.camera_true.image_size_wh,
            pixel_size_mm=ph.camera_true.pixel_size_mm,
        )
        board = ph.board_pose if boards else None
        fx = ph.fixed_pose and fixed
        items.append(
            LabelItem(
                name=ph.name,
                candidates=cands,
                pose_key=ph.camera_id if fx else ph.name,
                free_pose=not fx,
                board=board,
                grid_key=ph.grid.to_dict().__repr__(),
                grid=ph.grid,
            )
        )
    return items


def test_hand_held_camera_needs_no_hint():
    truth = hand_held_views(3, n_photos=6)
    items = _items(truth, {"frame02", "frame05"}, fixed=False, boards=False)
    assert all(len(it.candidates.candidates) == 2 for it in items)
    dec = decide_labelling(items)
    assert all(d.index is not None and d.decided_by == "free pose" for d in dec)


def test_stereo_rig_and_moved_board_are_labelled_consistently():
    truth = stereo_rig_views(5, n_poses=5)
    turn = {"right02", "right04", "left03"}
    items = _items(truth, turn)
    dec = decide_labelling(items)
    assert all(d.error is None for d in dec), [d.error for d in dec]
    for it, d in zip(items, dec):
        got = it.candidates.candidates[d.index].ordering
        assert d.decided_by == "shared poses"
        # the pair's two photos agree: both as found, or both undoing their own turn relative to the other
        other = next(o for o in items if o.board == it.board and o.name != it.name)
        od = dec[items.index(other)]
        same = (it.name in turn) == (other.name in turn)
        og = other.candidates.candidates[od.index].ordering
        assert (got == og) == same, (it.name, got, other.name, og)


def test_fixed_camera_on_one_static_sheet_cannot_decide_and_says_so():
    # one fixed camera, two photos of the same floor grid: both labellings close the loop
    truth = hand_held_views(4, n_photos=1)
    ph = truth.photos[0]
    cands = grid_candidates(
        ph.grid, ph.points_px, image_size_wh=ph.camera_true.image_size_wh, pixel_size_mm=ph.camera_true.pixel_size_mm
    )
    items = [LabelItem(f"p{k}", cands, pose_key="wall", grid=ph.grid) for k in range(2)]
    dec = decide_labelling(items)
    assert all(d.index is None for d in dec)
    assert "the grid's symmetry leaves 2" in dec[0].error and "position_hint_m" in dec[0].error


@pytest.mark.parametrize("hint_first", [True, False])
def test_a_hint_on_one_photo_decides_its_fixed_camera(hint_first):
    truth = hand_held_views(4, n_photos=1)
    ph = truth.photos[0]
    cands = grid_candidates(
        ph.grid, ph.points_px, image_size_wh=ph.camera_true.image_size_wh, pixel_size_mm=ph.camera_true.pixel_size_mm
    )
    hint = tuple(ph.camera_true.position_m + 0.02)
    items = [
        LabelItem("p0", cands, pose_key="wall", grid=ph.grid, position_hint_m=hint if hint_first else None),
        LabelItem("p1", cands, pose_key="wall", grid=ph.grid, position_hint_m=None if hint_first else hint),
    ]
    dec = decide_labelling(items)
    assert all(d.index is not None for d in dec)
    for d in dec:
        pos = cands.candidates[d.index].position_m
        assert np.linalg.norm(pos - ph.camera_true.position_m) < 0.05
