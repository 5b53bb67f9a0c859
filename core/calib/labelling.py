"""Labelling a symmetric grid without hints where the labelling cannot matter, or where shared poses decide.

A 4 x 3 grid seen from above has two proper labellings (the finder's order and its 180-degree
turn; four for a square grid with equal pitches): each fits the photo exactly as well, with the
camera turned about the grid's centre (:mod:`core.calib.correspondences`). Olsen & Hoover ask the
user for the left-most dot; ``position_hint_m`` does the same. Across the photos of a survey the
labelling is often decided, or does not matter (docs/file_format.md, "Labelling without hints"):

- **a free pose** (``"free pose"``): the photo of a hand-held camera (a ``camera_id`` shared by
  several photos, without ``fixed_pose``) of fixed world points (a sheet, no placements: the
  caller decides, :attr:`LabelItem.free_pose`) has a pose of its own that nothing else uses: any
  proper labelling gives the same intrinsics and the same fit; only that photo's pose turns.
- **a free board** (``"board pose"``): a photo whose ``board_pose`` no other photo names: the
  board's unknown pose absorbs the turn, the camera's pose is the same either way.
- **shared poses decide** (``"shared poses"``): photos tied in a loop (one fixed camera on
  several floor grids; a stereo rig and a board moved to several poses) fit together only with
  consistent labellings. The photos are edges of a graph between pose nodes (a fixed camera, or
  one photo) and frames (the world, or a board); the labellings are enumerated breadth first from
  the world (else from the group's first board) with each node's pose propagated from the quick
  single-view cameras, keeping only assignments in which every loop closes (rotations within
  :data:`LOOP_ROT_DEG`, positions within :data:`LOOP_POS_FRACTION` of the camera's distance). Two
  consistent assignments are the same answer when they put every camera at the same pose (world
  frame), or at the same relative pose (a group tied to no world frame, whose boards' turns are
  free); the group is decided when one answer remains. A board whose photos all show the same
  grid absorbs the turn of the first photo that reaches it (no branching there).
- otherwise the hints decide (``position_hint_m`` of a photo of the world, ``leftmost_dot`` of any
  photo), and a photo still ambiguous fails with the message naming its candidate positions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import AmbiguityError
from ..geometry.transforms import matrix_to_rotvec
from ..target import GridSpec
from .correspondences import GridCandidates, ambiguity_message, choose_by_hints

#: Loop closure tolerances of the quick single-view cameras (their twins differ by 90 or 180 degrees).
LOOP_ROT_DEG = 25.0
LOOP_POS_FRACTION = 1.0
#: Enumeration limits (assignments kept, search nodes visited) per group.
MAX_ASSIGNMENTS = 2048
MAX_VISITS = 200_000

_WORLD = ("world",)


@dataclass(frozen=True, eq=False)
class LabelItem:
    """One photo for :func:`decide_labelling`.

    Attributes:
        name: photo name.
        candidates: its proper labellings (:func:`core.calib.correspondences.grid_candidates`).
        pose_key: the pose node: the ``camera_id`` of a fixed camera, else the photo name.
        free_pose: the pose is a hand-held camera's, used by this photo only.
        board: the ``board_pose`` id, or None (the world).
        grid_key: a hashable description of its grid (photos of one board with equal keys show
            the same grid).
        position_hint_m, leftmost_dot_rc, grid: the photo's hints (``grid`` checks leftmost_dot).
    """

    name: str
    candidates: GridCandidates
    pose_key: str
    free_pose: bool = False
    board: str | None = None
    grid_key: object = None
    position_hint_m: tuple | None = None
    leftmost_dot_rc: tuple | None = None
    grid: GridSpec | None = None


@dataclass(frozen=True)
class LabelDecision:
    """The chosen candidate index and how it was decided, or ``error`` (then ``index`` is None)."""

    index: int | None
    decided_by: str | None
    error: str | None = None


def _pose(c) -> tuple[np.ndarray, np.ndarray]:
    cam = c.camera
    return np.asarray(cam.R_cam_world, float), np.asarray(cam.t_cam_world_m, float)


def _compose(A, B):
    return A[0] @ B[0], A[0] @ B[1] + A[1]


def _inv(A):
    return A[0].T, -A[0].T @ A[1]


def _close(A, B, scale: float) -> bool:
    """Two rigid transforms agree within the loop tolerances (positions relative to ``scale``)."""
    dR = A[0].T @ B[0]
    ang = np.degrees(np.linalg.norm(matrix_to_rotvec(dR)))
    return bool(ang < LOOP_ROT_DEG and np.linalg.norm(A[1] - B[1]) < LOOP_POS_FRACTION * max(scale, 1e-9))


def _misfit(A, B, scale: float) -> float:
    dR = A[0].T @ B[0]
    return float(np.linalg.norm(matrix_to_rotvec(dR)) + np.linalg.norm(A[1] - B[1]) / max(scale, 1e-9))


def decide_labelling(items: Sequence[LabelItem]) -> list[LabelDecision]:
    """Choose every photo's labelling (module docstring).

    Returns:
        one :class:`LabelDecision` per item, in order.

    A photo whose two hints disagree gets that sentence as its ``error``.
    """
    n = len(items)
    out: list[LabelDecision | None] = [None] * n
    fixed: dict[int, int] = {}
    for i, it in enumerate(items):
        try:
            k, how = choose_by_hints(
                it.candidates,
                position_hint_m=it.position_hint_m if it.board is None else None,
                leftmost_dot_rc=it.leftmost_dot_rc,
                grid=it.grid,
            )
        except (AmbiguityError, ValueError) as exc:  # the photo's two hints disagree: that photo fails
            fixed[i] = -1
            out[i] = LabelDecision(None, None, str(exc))
            continue
        if k is not None:
            fixed[i] = k
            out[i] = LabelDecision(k, how)
    # free edges: a hand-held camera's own pose, or a board no other photo names
    board_count: dict[str, int] = {}
    for it in items:
        if it.board is not None:
            board_count[it.board] = board_count.get(it.board, 0) + 1
    pendant = np.zeros(n, dtype=bool)
    for i, it in enumerate(items):
        by_board = it.board is not None and board_count[it.board] == 1
        if it.free_pose or by_board:
            pendant[i] = True
            if out[i] is None:
                fixed[i] = 0
                out[i] = LabelDecision(0, "free pose" if it.free_pose else "board pose")
    # the rest: groups of photos tied through shared pose nodes and frames
    nodes: dict[tuple, list[int]] = {}
    for i in range(n):
        if fixed.get(i) == -1:
            pendant[i] = True
    for i, it in enumerate(items):
        if pendant[i]:
            continue
        nodes.setdefault(("pose", it.pose_key), []).append(i)
        nodes.setdefault(_WORLD if it.board is None else ("board", it.board), []).append(i)
    edge_nodes = {
        i: (("pose", it.pose_key), _WORLD if it.board is None else ("board", it.board))
        for i, it in enumerate(items)
        if not pendant[i]
    }
    seen_edges: set[int] = set()
    for i in sorted(edge_nodes):
        if i in seen_edges:
            continue
        group = _component(i, edge_nodes, nodes)
        seen_edges.update(group)
        undecided = [e for e in group if e not in fixed]
        if not undecided:
            continue
        for e, dec in _decide_group(group, items, fixed, edge_nodes, nodes).items():
            out[e] = dec
    return [d if d is not None else LabelDecision(None, None, "internal: no decision") for d in out]


def _component(start: int, edge_nodes: dict, nodes: dict) -> list[int]:
    todo, got = [start], {start}
    while todo:
        e = todo.pop()
        for nd in edge_nodes[e]:
            for f in nodes[nd]:
                if f not in got:
                    got.add(f)
                    todo.append(f)
    return sorted(got)


def _decide_group(group, items, fixed, edge_nodes, nodes) -> dict[int, LabelDecision]:
    has_world = any(_WORLD in edge_nodes[e] for e in group)
    root = _WORLD if has_world else next(edge_nodes[e][1] for e in group)
    # edge order: breadth first from the root, each edge touching a node reached before it
    order, reached = [], {root}
    remaining = list(group)
    while remaining:
        nxt = [e for e in remaining if edge_nodes[e][0] in reached or edge_nodes[e][1] in reached]
        if not nxt:  # cannot happen in a connected group
            break
        for e in nxt:
            order.append(e)
            reached.update(edge_nodes[e])
        remaining = [e for e in remaining if e not in nxt]
    # a board whose photos all show one grid absorbs the turn of the first photo reaching it
    same_grid: dict[str, set[object]] = {}
    for e in group:
        b = edge_nodes[e][1]
        if b != _WORLD:
            same_grid.setdefault(b, set()).add(items[e].grid_key)
    wlog_board = {b for b, keys in same_grid.items() if len(keys) == 1 and None not in keys}
    scale = np.median([np.linalg.norm(_pose(c)[1]) for e in group for c in items[e].candidates.candidates] or [1.0])
    results: list[tuple[dict, dict, float]] = []
    visits = [0]

    def rec(k: int, poses: dict, assign: dict, cost: float) -> None:
        visits[0] += 1
        if len(results) >= MAX_ASSIGNMENTS or visits[0] > MAX_VISITS:
            return
        if k == len(order):
            results.append((dict(assign), dict(poses), cost))
            return
        e = order[k]
        pn, fn = edge_nodes[e]
        cands = items[e].candidates.candidates
        options = [fixed[e]] if e in fixed else list(range(len(cands)))
        if e not in fixed and fn != _WORLD and fn in wlog_board and fn not in poses:
            options = options[:1]
        for c in options:
            T_cam_frame = _pose(cands[c])  # p_cam = R p_frame + t
            new = {}
            if fn in poses and pn in poses:
                pred = _compose(_inv(poses[pn]), poses[fn])  # T_cam_frame through the graph
                # compare as the camera's pose in the frame: scale-free rotation, position in metres
                if not _close(_inv(pred), _inv(T_cam_frame), scale):
                    continue
                extra = _misfit(_inv(pred), _inv(T_cam_frame), scale)
            elif fn in poses:
                new[pn] = _compose(poses[fn], _inv(T_cam_frame))  # T_root_cam
                extra = 0.0
            elif pn in poses:
                new[fn] = _compose(poses[pn], T_cam_frame)  # T_root_frame
                extra = 0.0
            else:
                new[fn] = (np.eye(3), np.zeros(3)) if fn == root else None
                if new[fn] is None:
                    continue
                new[pn] = _compose(new[fn], _inv(T_cam_frame))
                extra = 0.0
            poses.update(new)
            assign[e] = c
            rec(k + 1, poses, assign, cost + extra)
            del assign[e]
            for key in new:
                del poses[key]

    start = {root: (np.eye(3), np.zeros(3))}
    rec(0, start, {}, 0.0)
    undecided = [e for e in group if e not in fixed]
    names = ", ".join(items[e].name for e in undecided[:6]) + (" ..." if len(undecided) > 6 else "")
    if not results:
        msg = (
            "its labelling agrees with none of the photos it shares a camera or a board with (" + names + "): "
            "check their grids' origin_m / steps, camera_id, fixed_pose and board_pose"
        )
        return {e: LabelDecision(None, None, msg) for e in undecided}
    # answers: the cameras' poses (world frame) or their poses relative to the group's first camera
    pose_nodes = sorted({edge_nodes[e][0] for e in group if not items[e].free_pose})
    classes: list[list[int]] = []
    for r_idx, (_, poses, _) in enumerate(results):
        sig = _signature(poses, pose_nodes, has_world)
        for cl in classes:
            if all(_close(a, b, scale) for a, b in zip(sig, _signature(results[cl[0]][1], pose_nodes, has_world))):
                cl.append(r_idx)
                break
        else:
            classes.append([r_idx])
    if len(classes) > 1 and has_world:
        # position hints of the group's photos of the world pick among the answers
        keep = []
        for cl in classes:
            a, poses, _ = results[cl[0]]
            ok = True
            for e in group:
                h = items[e].position_hint_m
                if h is None or items[e].board is not None:
                    continue
                cands = items[e].candidates.candidates
                d = [np.linalg.norm(c.position_m - np.asarray(h, float)) for c in cands]
                ok &= int(np.argmin(d)) == a[e]
            if ok:
                keep.append(cl)
        if keep:
            classes = keep
    if len(classes) > 1:
        extra = (
            ""
            if len(group) == 1
            else (" (and the photos it shares a camera or a board with, " + names + ", do not decide it)")
        )
        return {e: LabelDecision(None, None, ambiguity_message(items[e].candidates, extra=extra)) for e in undecided}
    best = min(classes[0], key=lambda r: results[r][2])
    assign = results[best][0]
    how = "shared poses" if len(pose_nodes) > 1 or has_world else "board pose"
    return {e: LabelDecision(assign[e], how) for e in undecided}


def _signature(poses: dict, pose_nodes: list, has_world: bool) -> list:
    """The cameras' poses (T_root_cam) that make an answer: absolute with a world frame, else
    relative to the group's first camera."""
    got = [poses[p] for p in pose_nodes if p in poses]
    if has_world or not got:
        return got
    ref_inv = _inv(got[0])
    return [_compose(ref_inv, g) for g in got]
