"""Shared poses of the joint solve: fixed cameras (``fixed_pose``), hand-held boards (``board_pose``),
their gauge and their initial values (Pedersini, Sarti & Tubaro 1999, Sec. 4: MVSC -> MVMC).

Pedersini's multi-view multi-camera setting has cameras fixed on a rig and a target moved between
acquisitions, its 6-DoF motion estimated with the cameras. In a survey:

- a **pose node** is one camera pose: every photo of a ``camera_id`` with ``fixed_pose`` shares
  one (the camera did not move), every other photo has its own;
- a **frame** is what a photo's grid is given in: the world (the floor, its placements, fixed
  world points) or a hand-held **board** (``board_pose``), whose pose ``T_world_board`` is unknown
  and shared by the photos naming it.

Every photo is an edge between its pose node and its frame. A connected group of boards and pose
nodes that reaches no world frame (a stereo rig and a board moved by hand, nothing on the floor)
has a free 6-DoF gauge: its first board (in photo order) is held at its initial pose, the
identity unless ``NetworkProblem.initial_board_poses`` says otherwise, so a survey of boards only
has the first board pose as its world frame (docs/file_format.md: the one exception to the floor
convention). Any further such group is held the same way and named in a warning (its poses are
relative to its own first board, not to the floor).

Initial values (Pedersini's averaging of the single-view solutions): the world and the held
boards are posed first; then, breadth first, every node next to posed ones gets the average of
what its edges say (rotations by the chordal mean, camera centres and board origins by the mean),
from each photo's ``initial_camera`` (its pose relative to its own frame).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ...errors import InputError
from ...geometry.transforms import orthonormalize

#: The world frame's index among the frames of :func:`rig_layout` (boards are 0, 1, ...).
WORLD = -1


@dataclass(frozen=True, eq=False)
class RigLayout:
    """Which pose and which frame every photo uses, and the gauge of the boards.

    Attributes:
        photo_pose: (M,) pose node of each photo.
        pose_names: (NP,) a pose node's name: the ``camera_id`` of a fixed camera, else the photo.
        pose_fixed: (NP,) bool, the node is a fixed camera's (``fixed_pose``).
        pose_group: (NP,) the physical camera (``camera_id`` or the photo name) of each node.
        photo_board: (M,) board index of each photo, :data:`WORLD` (-1) for a photo of the world.
        board_ids: (B,) ids, in order of first appearance.
        gauge_boards: indices of the boards held at their initial pose.
        warnings: sentences about groups tied to nothing in the world frame.
        boards_only: no photo (that has dots) sees the world: the world frame is the first board.
    """

    photo_pose: np.ndarray
    pose_names: tuple[str, ...]
    pose_fixed: np.ndarray
    pose_group: tuple[str, ...]
    photo_board: np.ndarray
    board_ids: tuple[str, ...]
    gauge_boards: tuple[int, ...]
    warnings: tuple[str, ...]
    boards_only: bool

    @property
    def n_poses(self) -> int:
        return len(self.pose_names)

    @property
    def n_boards(self) -> int:
        return len(self.board_ids)


def _camera_id(ph) -> str:
    return ph.camera_id or ph.name


def check_rig_consistency(photos: Sequence) -> None:
    """``fixed_pose``, ``lens_model`` and ``fit_sx`` must be the same on every photo of one ``camera_id``.

    Raises:
        InputError: naming the camera id and the two photos that disagree.
    """
    first: dict[str, int] = {}
    for j, ph in enumerate(photos):
        cid = _camera_id(ph)
        if cid not in first:
            first[cid] = j
            continue
        a = photos[first[cid]]
        for name in ("fixed_pose", "lens_model", "fit_sx"):
            va, vb = getattr(a, name, None), getattr(ph, name, None)
            if va != vb:
                raise InputError(
                    f"photos {a.name!r} and {ph.name!r} share camera_id {cid!r} but {name} is {va!r} on one and "
                    f"{vb!r} on the other: give every photo of one camera the same {name}",
                    field=f"cameras[{j}].{name}",
                )


def rig_layout(photos: Sequence, seen: np.ndarray | None = None) -> RigLayout:
    """The pose nodes, frames and board gauge of a network's photos (module docstring).

    Args:
        photos: ``NetworkPhoto``-like objects (``name``, ``camera_id``, ``fixed_pose``,
            ``board_pose``; the last two optional attributes).
        seen: (M,) bool, photos that have dots in the solve (excluded photos tie nothing);
            None: all.

    Returns:
        :class:`RigLayout`.
    """
    M = len(photos)
    seen = np.ones(M, dtype=bool) if seen is None else np.asarray(seen, dtype=bool)
    names: list[str] = []
    fixed: list[bool] = []
    group: list[str] = []
    node_of: dict[str, int] = {}
    photo_pose = np.zeros(M, dtype=int)
    for j, ph in enumerate(photos):
        cid = _camera_id(ph)
        if getattr(ph, "fixed_pose", False):
            if cid not in node_of:
                node_of[cid] = len(names)
                names.append(cid)
                fixed.append(True)
                group.append(cid)
            photo_pose[j] = node_of[cid]
        else:
            photo_pose[j] = len(names)
            names.append(ph.name)
            fixed.append(False)
            group.append(cid)
    board_ids = tuple(dict.fromkeys(b for b in (getattr(ph, "board_pose", None) for ph in photos) if b is not None))
    photo_board = np.array(
        [WORLD if getattr(ph, "board_pose", None) is None else board_ids.index(ph.board_pose) for ph in photos],
        dtype=int,
    ).reshape(M)
    NP, B = len(names), len(board_ids)
    # union-find over nodes: 0..NP-1 poses, NP..NP+B-1 boards, NP+B the world
    parent = list(range(NP + B + 1))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    world = NP + B
    for j in np.flatnonzero(seen):
        f = world if photo_board[j] == WORLD else NP + photo_board[j]
        ra, rb = find(int(photo_pose[j])), find(f)
        if ra != rb:
            parent[ra] = rb
    boards_only = not any(photo_board[j] == WORLD for j in np.flatnonzero(seen))
    gauge: list[int] = []
    warnings: list[str] = []
    done_roots: set[int] = set()
    for b in range(B):
        root = find(NP + b)
        if root == find(world) or root in done_roots:
            continue
        if not any(seen[j] and photo_board[j] == b for j in range(M)):
            continue  # a board none of whose photos has dots: nothing to fix
        done_roots.add(root)
        gauge.append(b)
        if boards_only and len(gauge) == 1:
            continue  # the documented world frame of a survey of boards only
        members_b = [board_ids[k] for k in range(B) if find(NP + k) == root]
        members_p = [names[p] for p in range(NP) if find(p) == root]
        warnings.append(
            f"board(s) {', '.join(members_b[:6])}{' ...' if len(members_b) > 6 else ''} and camera(s) "
            f"{', '.join(members_p[:6])}{' ...' if len(members_p) > 6 else ''} are tied to nothing in the world "
            f"frame: board {board_ids[b]!r} is held at its initial pose and their poses are relative to it; "
            "photograph one of these boards with a camera that also sees the floor (or another board of the "
            "first group) to tie them in"
        )
    return RigLayout(
        photo_pose=photo_pose,
        pose_names=tuple(names),
        pose_fixed=np.array(fixed, dtype=bool).reshape(NP),
        pose_group=tuple(group),
        photo_board=photo_board,
        board_ids=board_ids,
        gauge_boards=tuple(gauge),
        warnings=tuple(warnings),
        boards_only=bool(boards_only and B > 0),
    )


def mean_rotation(Rs: Sequence[np.ndarray]) -> np.ndarray:
    """Chordal L2 mean of rotations (the rotation nearest to their sum)."""
    return orthonormalize(np.sum(np.asarray(Rs, dtype=float).reshape(-1, 3, 3), axis=0))


def initial_rig_poses(
    layout: RigLayout, photos: Sequence, initial_board_poses: dict | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Initial camera poses (per pose node, ``T_cam_world``) and board poses (``T_world_board``).

    Args:
        layout: :func:`rig_layout`.
        photos: the photos; ``initial_camera`` is each one's pose relative to its own frame.
        initial_board_poses: {board id: (R_world_board, t_world_board_m)} given starts.

    Returns:
        (R_cam_world (NP, 3, 3), t_cam_world_m (NP, 3), R_world_board (B, 3, 3),
        t_world_board_m (B, 3)); a node no photo reaches keeps its first photo's own pose, or the
        identity.
    """
    NP, B = layout.n_poses, layout.n_boards
    given = dict(initial_board_poses or {})
    Rp = np.tile(np.eye(3), (NP, 1, 1))
    tp = np.zeros((NP, 3))
    Rb = np.tile(np.eye(3), (B, 1, 1))
    tb = np.zeros((B, 3))
    posed_p = np.zeros(NP, dtype=bool)
    posed_b = np.zeros(B, dtype=bool)
    for b, bid in enumerate(layout.board_ids):
        if bid in given:
            R, t = given[bid]
            Rb[b], tb[b], posed_b[b] = np.asarray(R, float), np.asarray(t, float).reshape(3), True
    for b in layout.gauge_boards:
        posed_b[b] = True  # identity unless given
    edges = [(j, int(layout.photo_pose[j]), int(layout.photo_board[j])) for j in range(len(photos))]
    while True:
        # pose nodes next to the world or posed boards
        est_p: dict[int, list] = {}
        for j, p, f in edges:
            if posed_p[p] or (f != WORLD and not posed_b[f]):
                continue
            cam = photos[j].initial_camera
            Rc, tc = cam.R_cam_world, cam.t_cam_world_m
            if f == WORLD:
                R, t = Rc, tc
            else:
                R = Rc @ Rb[f].T
                t = tc - R @ tb[f]
            est_p.setdefault(p, []).append((R, t))
        for p, lst in est_p.items():
            if len(lst) == 1:  # one photo: its own pose, unchanged
                Rp[p], tp[p] = lst[0]
            else:
                R = mean_rotation([r for r, _ in lst])
                Rp[p], tp[p] = R, -R @ np.mean([-r.T @ t for r, t in lst], axis=0)
            posed_p[p] = True
        # boards next to posed pose nodes
        est_b: dict[int, list] = {}
        for j, p, f in edges:
            if f == WORLD or posed_b[f] or not posed_p[p]:
                continue
            cam = photos[j].initial_camera
            Rc, tc = cam.R_cam_world, cam.t_cam_world_m
            est_b.setdefault(f, []).append((Rp[p].T @ Rc, Rp[p].T @ (tc - tp[p])))
        for f, lst in est_b.items():
            Rb[f] = lst[0][0] if len(lst) == 1 else mean_rotation([r for r, _ in lst])
            tb[f] = np.mean([t for _, t in lst], axis=0)
            posed_b[f] = True
        if not est_p and not est_b:
            break
    for p in np.flatnonzero(~posed_p):  # reached by nothing (an isolated photo): its own pose
        js = [j for j, q, _ in edges if q == p]
        if js:
            cam = photos[js[0]].initial_camera
            Rp[p], tp[p] = cam.R_cam_world, cam.t_cam_world_m
    return Rp, tp, Rb, tb
