"""Synthetic domino networks: tiles leapfrogged along a path, cameras, observations (Olsen & Hoover 2001).

Size: over 800 lines on purpose: the one generator of synthetic networks (core/sim/synthetic is
the single source of ground truth); the site shapes, the leapfrog laying, the observations and the
fault injections all build and modify the same SyntheticNetwork.

A site in the spirit of Olsen & Hoover's Fig. 4 (two rooms and a hallway, 12 cameras, 8 dotted
tiles plus blanks leapfrogged around a loop through the doorways), generalised to any number
of cameras so the joint solver can be scaled:

- The deployment path is a sequence of *view blocks*, each 2 x 2 tile cells on the tile lattice
  (cell (i, j) has its corner at (i L, j W), yaw 0; L x W = 1.020 x 0.764 m). Camera k sees the
  4 x 4 dots of block k. ``shape="loop"`` puts the blocks on the perimeter of a rectangle,
  ``shape="corridor"`` on a straight line.
- Leapfrog (Olsen & Hoover Sec. 5): in step k the four tiles of block k are laid (each against a
  tile already on the floor: its ``adjoins``); the tile laid last in step k-1 stays, becoming
  the one the first tile of step k is laid against. ``gap_cells`` blank tiles may link blocks.
  With ``advance=1`` (corridor only) consecutive blocks overlap by one column of cells, whose
  two tiles stay for both steps and are seen by both cameras.
- Placement errors accumulate along the deployment: each tile's true pose is its parent's true
  pose composed with the nominal relative pose plus N(0, sigma_adjoin_m) in x and y (world axes)
  and N(0, sigma_adjoin_yaw_deg) in yaw, exactly the prior the solver uses. The first tile
  lies at its nominal pose (the world frame is its nominal frame).
- ``close_loop``: the first tile stays on the floor for the whole deployment and the last tile
  is laid against its predecessor and also listed as adjoining the first; the accumulated drift
  appears as the misfit of that closing prior (Olsen & Hoover measured 50 mm over 42 adjoinments).
- ``n_surveyed``: that many dotted tiles, spread along the path, are surveyed: their nominal
  ``corner_m`` / ``yaw_deg`` are the true pose plus N(0, sigma_survey_m / sigma_survey_yaw_deg).

All randomness comes from the explicit seed.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ...geometry.camera_model import TsaiCamera
from ...geometry.conventions import image_centre_px
from ...geometry.transforms import look_at_cv
from ...target import DominoTarget, GridSpec, Placement, yaw_matrix
from .views import rng_from

if TYPE_CHECKING:
    from typing import Any

    from ...calib.network_solver import NetworkProblem
    from ...hints import ArrayLike, Seed

_BLOCK = ((0, 0), (1, 0), (0, 1), (1, 1))


@dataclass(frozen=True, eq=False)
class SyntheticPhoto:
    """One camera's calibration photo in a synthetic network.

    Attributes:
        name: photo (camera) name.
        camera_id: physical camera (photos sharing it share intrinsics).
        step: leapfrog step of the photo.
        grid: the grid spec as the survey states it (nominal lattice).
        camera_true: the true camera.
        focal_length_mm: the nominal lens (survey ``focal_length_mm``).
        points_px_true: (16, 2) exact projections of the TRUE dot positions, grid (r, c) order.
        points_px: (16, 2) the same plus pixel noise (the measurements).
        block_idx: index of the view block it looks at.
    """

    name: str
    camera_id: str
    step: int
    grid: GridSpec
    camera_true: TsaiCamera
    focal_length_mm: float
    points_px_true: np.ndarray
    points_px: np.ndarray
    block_idx: int


@dataclass(frozen=True, eq=False)
class SyntheticNetwork:
    """A simulated site: nominal and true placements, photos, and the truth to score against.

    Attributes:
        target: tile geometry.
        placements_nominal: the survey's placements (what the solver is given).
        placements_true: the same ids with their TRUE corner_m / yaw_deg.
        photos: the photos, one per camera, in step order.
        sigma_px: pixel noise std per axis used for ``points_px``.
        closing_pairs: (placement id, adjoined id) of loop-closing adjoinments.
        n_adjoinments_loop: adjoinments around the loop (0 when not closed).
    """

    target: DominoTarget
    placements_nominal: tuple[Placement, ...]
    placements_true: tuple[Placement, ...]
    photos: tuple[SyntheticPhoto, ...]
    sigma_px: float
    closing_pairs: tuple[tuple[str, str], ...] = ()
    n_adjoinments_loop: int = 0

    # ----------------------------------------------------------------- truth helpers
    def placement(self, pid: str, *, true: bool) -> Placement:
        """The nominal or true placement of id ``pid``."""
        seq = self.placements_true if true else self.placements_nominal
        for p in seq:
            if p.id == pid:
                return p
        raise KeyError(pid)

    def dot_placements(self, j: int) -> list[str]:
        """Placement id of every grid dot of photo j (row-major)."""
        ph = self.photos[j]
        return _dot_placements(ph.grid, ph.step, self._by_step, self.target)

    @functools.cached_property
    def _by_step(self) -> dict:
        return _placements_by_step(self.placements_nominal)

    @functools.cached_property
    def _index(self) -> dict:
        return {p.id: i for i, p in enumerate(self.placements_nominal)}

    def true_world_points(self, j: int) -> np.ndarray:
        """(16, 3) TRUE world positions of photo j's grid dots (row-major), metres."""
        ph = self.photos[j]
        P = ph.grid.points_world_m()
        out = np.zeros_like(P)
        for d, pid in enumerate(self.dot_placements(j)):
            nom, tru = self.placements_nominal[self._index[pid]], self.placements_true[self._index[pid]]
            q = (P[d, :2] - np.asarray(nom.corner_m)) @ yaw_matrix(nom.yaw_deg)
            dots = self.target.dot_centres_local_m(nom.kind)  # the exact dot (a surveyed
            q = dots[np.argmin(np.linalg.norm(dots - q, axis=1))]  # corner is off the lattice)
            out[d, :2] = tru.local_to_world_m(q[None])[0]
        return out

    def nominal_world_points(self, j: int) -> np.ndarray:
        """(16, 3) nominal world positions of photo j's grid dots (the survey's), metres."""
        return self.photos[j].grid.points_world_m()

    def true_cameras(self) -> list[TsaiCamera]:
        return [ph.camera_true for ph in self.photos]

    def survey_dict(
        self, *, check_ids: Sequence[str] = (), sigma_check_m: float = 0.002, rng: Seed | None = None
    ) -> dict:
        """This site as a ``domino-survey/1`` dict with measured ``points_px`` (no photos).

        ``check_ids``: placements held out as check tiles (``surveyed`` + ``check_only``), their
        ``corner_m`` the TRUE corner plus N(0, sigma_check_m) per axis (``rng``: the generator of
        that measurement error; default seeded 0), yaw the true yaw.
        """
        gen = rng_from(0 if rng is None else rng)
        cams = []
        for ph in self.photos:
            w, h = ph.camera_true.image_size_wh
            cams.append(
                {
                    "name": ph.name,
                    "points_px": [[float(u), float(v)] for u, v in ph.points_px],
                    "image_size_px": [int(w), int(h)],
                    "pixel_size_mm": list(ph.camera_true.pixel_size_mm),
                    "focal_length_mm": ph.focal_length_mm,
                    "step": ph.step,
                    "grid": ph.grid.to_dict(),
                    "position_hint_m": [float(v) for v in ph.camera_true.position_m],
                }
            )
        pls = []
        for p in self.placements_nominal:
            d = {
                "id": p.id,
                "kind": p.kind,
                "corner_m": list(p.corner_m),
                "yaw_deg": p.yaw_deg,
                "steps": list(p.steps),
                "adjoins": list(p.adjoins),
                "surveyed": bool(p.surveyed),
            }
            for k in ("sigma_m", "sigma_yaw_deg"):
                if getattr(p, k) is not None:
                    d[k] = getattr(p, k)
            if p.id in check_ids:
                t = self.placement(p.id, true=True)
                d.update(
                    surveyed=True,
                    check_only=True,
                    corner_m=[float(c + gen.normal(0.0, sigma_check_m)) for c in t.corner_m],
                    yaw_deg=t.yaw_deg,
                    sigma_m=sigma_check_m,
                )
            pls.append(d)
        t = self.target
        return {
            "format": "domino-survey/1",
            "target": {"tile_length_m": t.tile_length_m, "tile_width_m": t.tile_width_m, "dot_size_m": t.dot_size_m},
            "cameras": cams,
            "placements": pls,
        }

    def problem(
        self,
        initial_cameras: Sequence[TsaiCamera],
        *,
        measured: bool = True,
        anchor_id: str | None = None,
        fit_principal_point: bool = False,
        exact: bool = False,
    ) -> NetworkProblem:
        """A ``network_solver.NetworkProblem`` for this site.

        Args:
            initial_cameras: one initial camera per photo (e.g. Tsai on nominal placements).
            measured: include the pixel measurements (False: a plan, for ``predict_network``).
            anchor_id: gauge anchor placement (None: the solver's default).
            fit_principal_point: also estimate (Cx, Cy).
            exact: use the noise-free pixels instead of the noisy ones.
        """
        from ...calib.network_solver import NetworkPhoto, NetworkProblem  # late: synthetic must not need the solver

        photos = []
        for ph, cam in zip(self.photos, initial_cameras):
            pts = (ph.points_px_true if exact else ph.points_px) if measured else None
            photos.append(
                NetworkPhoto(
                    name=ph.name,
                    initial_camera=cam,
                    points_px=pts,
                    grid=ph.grid,
                    step=ph.step,
                    camera_id=ph.camera_id,
                    focal_length_mm=ph.focal_length_mm,
                    fit_principal_point=fit_principal_point,
                )
            )
        return NetworkProblem(
            photos=tuple(photos), placements=self.placements_nominal, target=self.target, anchor_id=anchor_id
        )


def _placements_by_step(placements) -> dict:
    out: dict = {}
    for p in placements:
        if p.kind == "dotted":
            for st in p.steps:
                out.setdefault(st, []).append(p)
    return out


def _dot_placements(grid: GridSpec, step: int, by_step: dict, target: DominoTarget) -> list[str]:
    P = grid.points_world_m()[:, :2]
    cand = by_step.get(step, [])
    hits = np.array([p.contains_xy(target, P) for p in cand])  # (n_cand, N)
    return [cand[int(np.argmax(hits[:, d]))].id for d in range(len(P))]


# ------------------------------------------------------------------------------------ paths
def loop_blocks(n_blocks: int, *, spacing_cells: int = 2, aspect: float = 1.0) -> list[tuple[int, int]]:
    """Lower-left cells of ``n_blocks`` 2x2 view blocks on a rectangle's perimeter, in order.

    Consecutive blocks (and the last and the first) are ``spacing_cells`` apart along x or y.
    ``aspect`` ~ the rectangle's x extent over its y extent in blocks.
    """
    if n_blocks < 4 or n_blocks % 2:
        raise ValueError(f"a loop needs an even number of blocks >= 4, got {n_blocks}")
    half = n_blocks // 2 + 2  # nx + ny
    nx = int(np.clip(round(half * aspect / (1 + aspect)), 2, half - 2))
    ny = half - nx
    pts = (
        [(i, 0) for i in range(nx)]
        + [(nx - 1, j) for j in range(1, ny)]
        + [(i, ny - 1) for i in range(nx - 2, -1, -1)]
        + [(0, j) for j in range(ny - 2, 0, -1)]
    )
    return [(i * spacing_cells, j * spacing_cells) for i, j in pts]


def corridor_blocks(n_blocks: int, *, spacing_cells: int = 2) -> list[tuple[int, int]]:
    """Lower-left cells of ``n_blocks`` view blocks on a straight line along +x."""
    return [(k * spacing_cells, 0) for k in range(n_blocks)]


def serpentine_blocks(n_blocks: int, gaps: Sequence[int], *, row_blocks: int) -> list[tuple[int, int]]:
    """Lower-left cells of ``n_blocks`` view blocks on a boustrophedon path: ``row_blocks`` blocks
    along +x, one step up (+y), the next row back along -x, and so on (a long open chain that
    covers a floor, as a leapfrog through a building's rooms does).

    ``gaps[k]`` blank cells separate block k from block k + 1 (len >= n_blocks - 1).
    """
    if row_blocks < 1:
        raise ValueError(f"row_blocks must be >= 1, got {row_blocks}")
    if len(gaps) < n_blocks - 1:
        raise ValueError(f"need {n_blocks - 1} gaps, got {len(gaps)}")
    out = [(0, 0)]
    direction = 1
    for k in range(1, n_blocks):
        x, y = out[-1]
        advance_cells = 2 + int(gaps[k - 1])
        if k % row_blocks == 0:  # turn: one row up, then back the other way
            out.append((x, y + advance_cells))
            direction = -direction
        else:
            out.append((x + direction * advance_cells, y))
    return out


def _adjacent(a, b) -> bool:
    return abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1


def _block_orders(block, start_neighbour, exit_dir, rng):
    """Orders of the 4 cells of ``block``: each cell adjacent to the previous one, the first
    adjacent to ``start_neighbour`` (or any when None), the last on the side ``exit_dir``."""
    cells = [(block[0] + a, block[1] + b) for a, b in _BLOCK]
    out = []
    for perm in itertools.permutations(cells):
        if start_neighbour is not None and not _adjacent(perm[0], start_neighbour):
            continue
        if not all(_adjacent(perm[i], perm[i + 1]) for i in range(3)):
            continue
        if exit_dir is not None:
            nxt = (perm[-1][0] + exit_dir[0], perm[-1][1] + exit_dir[1])
            if nxt in cells:
                continue
        out.append(list(perm))
    rng.shuffle(out)
    return out


def _lay_blocks(blocks, gap_cells, close_loop, rng, tries: int = 200):
    """Cells in laying order with (cell, step, parent index, kind); advance >= 2 blocks.

    ``gap_cells``: blank link cells between block k and k + 1 (an int for every link, or one
    per link: len n - 1, or n with ``close_loop``, the last one closing the loop)."""
    n = len(blocks)
    gaps = [int(gap_cells)] * n if np.ndim(gap_cells) == 0 else [int(g) for g in gap_cells] + [0]
    dirs: list[Any] = []  # (dx, dy) per link; None: no link after the last block
    for k in range(n):
        nxt = blocks[(k + 1) % n] if (close_loop or k + 1 < n) else None
        if nxt is None:
            dirs.append(None)
            continue
        d = (int(np.sign(nxt[0] - blocks[k][0])), int(np.sign(nxt[1] - blocks[k][1])))
        if abs(d[0]) + abs(d[1]) != 1:
            raise ValueError(f"blocks {k} and {(k + 1) % n} are not aligned along x or y")
        dirs.append(d)
    for _ in range(tries):
        laid: list[dict[str, Any]] = []  # dicts: cell, step, parent (index into laid or None), kind
        prev_last: Any = None  # the index of the last cell laid (set by the first block)
        ok = True
        for k, b in enumerate(blocks):
            parent = prev_last
            if k > 0 and gaps[k - 1]:
                d = dirs[k - 1]
                c = laid[prev_last]["cell"]
                for _g in range(gaps[k - 1]):
                    c = (c[0] + d[0], c[1] + d[1])
                    laid.append({"cell": c, "step": k, "parent": parent, "kind": "blank"})
                    parent = len(laid) - 1
            start_nb = laid[parent]["cell"] if parent is not None else None
            if k == 0 and close_loop:
                # the first tile must face the last block (it closes the loop)
                back = (-dirs[n - 1][0], -dirs[n - 1][1])
                orders = [
                    o
                    for o in _block_orders(b, None, dirs[0], rng)
                    if (o[0][0] + back[0], o[0][1] + back[1]) not in [(b[0] + a, b[1] + c) for a, c in _BLOCK]
                ]
            else:
                orders = _block_orders(b, start_nb, dirs[k], rng)
            if k == n - 1 and close_loop:
                first = laid[0]["cell"]
                d = dirs[k]
                want = []
                for o in orders:
                    c = o[-1]
                    for _g in range(gaps[n - 1] + 1):
                        c = (c[0] + d[0], c[1] + d[1])
                    if c == first:
                        want.append(o)
                orders = want
            if not orders:
                ok = False
                break
            for cell in orders[0]:
                laid.append({"cell": cell, "step": k, "parent": parent, "kind": "dotted"})
                parent = len(laid) - 1
            prev_last = parent
        if not ok:
            continue
        if close_loop and gaps[n - 1]:
            d = dirs[n - 1]
            c = laid[prev_last]["cell"]
            parent = prev_last
            for _g in range(gaps[n - 1]):
                c = (c[0] + d[0], c[1] + d[1])
                laid.append({"cell": c, "step": n - 1, "parent": parent, "kind": "blank"})
                parent = len(laid) - 1
            prev_last = parent
        return laid, prev_last
    raise ValueError("could not find a leapfrog laying order for these blocks; change the path")


# ------------------------------------------------------------------------------------ cameras
def _camera_for_block(
    centre_xy,
    outward_xy,
    grid_pts,
    rng,
    *,
    height_range_m,
    distance_range_m,
    f_mm,
    pixel_size_mm,
    image_size_wh,
    kappa1,
    pp,
    sx=1.0,
    margin=0.06,
    tries=400,
):
    w, h = image_size_wh
    for _ in range(tries):
        hgt = rng.uniform(*height_range_m)
        dist = rng.uniform(*distance_range_m)
        ang = np.arctan2(outward_xy[1], outward_xy[0]) + rng.normal(0.0, 0.5)
        pos = np.array([centre_xy[0] + dist * np.cos(ang), centre_xy[1] + dist * np.sin(ang), hgt])
        look = np.array([centre_xy[0] + rng.normal(0, 0.08), centre_xy[1] + rng.normal(0, 0.08), 0.0])
        R, t = look_at_cv(pos, look, float(rng.normal(0.0, 3.0)))
        cam = TsaiCamera(
            f_mm=f_mm,
            kappa1_per_mm2=kappa1,
            principal_point_px=pp,
            sx=sx,
            pixel_size_mm=pixel_size_mm,
            image_size_wh=image_size_wh,
            R_cam_world=R,
            t_cam_world_m=t,
        )
        uv = cam.project(grid_pts)
        if (
            np.all(np.isfinite(uv))
            and np.all(uv[:, 0] > margin * w)
            and np.all(uv[:, 0] < (1 - margin) * w)
            and np.all(uv[:, 1] > margin * h)
            and np.all(uv[:, 1] < (1 - margin) * h)
        ):
            return cam
    raise ValueError(
        "could not aim a camera at a view block so that its 4x4 dots fill the image; widen distance_range_m"
    )


def simulated_site(
    n_cameras: int = 12,
    *,
    seed: Seed,
    shape: str = "loop",
    advance: int = 2,
    gap_cells: int | Sequence[int] = 0,
    close_loop: bool = False,
    n_surveyed: int = 0,
    sigma_px: float = 0.15,
    sigma_adjoin_m: float = 0.0012,
    sigma_adjoin_yaw_deg: float = 0.05,
    sigma_survey_m: float = 0.002,
    sigma_survey_yaw_deg: float = 0.1,
    height_range_m: tuple[float, float] = (2.5, 3.0),
    distance_range_m: tuple[float, float] = (2.6, 3.6),
    f_mm: float = 6.0,
    f_rel_std: float = 0.02,
    kappa1_range_per_mm2: tuple[float, float] = (0.0, 0.004),
    pp_std_px: float = 0.0,
    sx_std: float = 0.0,
    pixel_size_mm: tuple[float, float] = (0.0074, 0.0074),
    image_size_wh: tuple[int, int] = (640, 480),
    photos_per_camera: int = 1,
    random_grid_order: bool = True,
    target: DominoTarget = DominoTarget(),
    aspect: float = 1.25,
    row_blocks: int | None = None,
) -> SyntheticNetwork:
    """A simulated leapfrog site (see the module docstring).

    Args:
        n_cameras: number of photos/cameras (one view block each).
        seed: int seed or numpy Generator (required).
        shape: "loop" (rectangle perimeter; even n_cameras >= 4), "corridor" (a straight line) or
            "serpentine" (:func:`serpentine_blocks`: rows of ``row_blocks`` blocks, a long open
            chain over a floor).
        advance: 2 (blocks touch; the last tile of a step stays) or 1 (corridor only: blocks
            overlap by one cell column, whose two tiles are seen in two steps).
        gap_cells: blank link tiles between consecutive blocks (advance 2): one int for every
            link, or (corridor, serpentine) one per link (n_cameras - 1 values).
        close_loop: the first tile stays and the last one also adjoins it (loop only).
        n_surveyed: number of surveyed dotted tiles (absolute priors), spread along the path.
        sigma_px: pixel noise std per axis.
        sigma_adjoin_m, sigma_adjoin_yaw_deg: placement error relative to the adjoined tile.
        sigma_survey_m, sigma_survey_yaw_deg: survey error of surveyed tiles.
        height_range_m, distance_range_m: camera height and horizontal distance to its block.
        f_mm, f_rel_std: nominal lens and the relative std of the true focal length.
        kappa1_range_per_mm2: uniform range of the true kappa1 (mm^-2).
        pp_std_px: std of the true principal point about the image centre (px).
        sx_std: std of the true pixel aspect (Tsai's sx) about 1 (0: square pixels; drawn after
            the other intrinsics, so the other draws of a seed do not change).
        pixel_size_mm, image_size_wh: sensor.
        photos_per_camera: consecutive photos taken by one physical camera (shared intrinsics).
        random_grid_order: label each camera's grid from a random corner / axis order.
        target: tile geometry.
        aspect: loop rectangle aspect (x over y, in blocks).
        row_blocks: blocks per row of a serpentine (default: about sqrt(2 n_cameras)).
    """
    rng = rng_from(seed)
    if shape not in ("loop", "corridor", "serpentine"):
        raise ValueError("shape must be 'loop', 'corridor' or 'serpentine'")
    if np.ndim(gap_cells) and shape == "loop":
        raise ValueError("per-link gap_cells need shape='corridor' or 'serpentine'")
    if close_loop and shape != "loop":
        raise ValueError("close_loop needs shape='loop'")
    if advance not in (1, 2):
        raise ValueError("advance must be 1 or 2")
    if advance == 1 and shape != "corridor":
        raise ValueError("advance=1 (overlapping views) is supported for shape='corridor'")
    L, W = target.tile_length_m, target.tile_width_m
    n = int(n_cameras)
    if advance == 1:
        blocks = corridor_blocks(n, spacing_cells=1)
        laid: list[dict[str, Any]] = []
        for k in range(n):
            b = blocks[k]
            if k == 0:
                for cell in [(0, 0), (0, 1), (1, 1), (1, 0)]:
                    laid.append({"cell": cell, "step": 0, "parent": len(laid) - 1 if laid else None, "kind": "dotted"})
            else:
                i0 = next(i for i, c in enumerate(laid) if c["cell"] == (b[0], 0))
                laid.append({"cell": (b[0] + 1, 0), "step": k, "parent": i0, "kind": "dotted"})
                laid.append({"cell": (b[0] + 1, 1), "step": k, "parent": len(laid) - 1, "kind": "dotted"})
        last = len(laid) - 1
    else:
        gap_n: Any = gap_cells  # an int or one per link (np.ndim tells)
        gaps = [int(gap_n)] * max(n - 1, 0) if np.ndim(gap_n) == 0 else [int(g) for g in gap_n]
        if len(gaps) != max(n - 1, 0) or min(gaps, default=0) < 0:
            raise ValueError(f"gap_cells: need one int >= 0 or {n - 1} of them (one per link), got {len(gaps)}")
        if shape == "loop":
            blocks = loop_blocks(n, spacing_cells=2 + int(gap_n), aspect=aspect)
        elif shape == "serpentine":
            rb = int(row_blocks) if row_blocks is not None else max(1, round(np.sqrt(2.0 * n)))
            blocks = serpentine_blocks(n, gaps, row_blocks=rb)
        else:
            blocks = [(0, 0)]
            for g in gaps:
                blocks.append((blocks[-1][0] + 2 + g, 0))
        laid, last = _lay_blocks(blocks, int(gap_n) if shape == "loop" else gaps, close_loop, rng)

    # steps during which each tile lies untouched
    n_steps = n
    steps_of = []
    last_child_step: dict[int, int] = {}  # parent -> latest step of a child laid in a later step
    for d in laid:
        p = d["parent"]
        if p is not None and d["step"] > laid[p]["step"]:
            last_child_step[p] = max(last_child_step.get(p, -1), d["step"])
    for i, c in enumerate(laid):
        s0 = c["step"]
        if advance == 1:
            col = c["cell"][0]
            steps = [s for s in (col - 1, col) if 0 <= s < n_steps and s >= s0]
        else:
            steps = [s0]
            if i in last_child_step:  # kept for the next step's first tile
                steps = list(range(s0, last_child_step[i] + 1))
        steps_of.append(steps)
    closing: tuple[tuple[int, int], ...] = ()
    if close_loop:
        steps_of[0] = list(range(n_steps))
        closing = ((last, 0),)

    # true poses: a random walk along the laying order (parent's true pose o nominal relative + error)
    ids = [f"t{i:03d}" if len(laid) > 999 else f"t{i:02d}" for i in range(len(laid))]
    nom_c = np.array([[c["cell"][0] * L, c["cell"][1] * W] for c in laid], dtype=float)
    nom_yaw = np.zeros(len(laid))
    tru_c = nom_c.copy()
    tru_yaw = nom_yaw.copy()
    # per-adjoinment errors (x, y m; yaw deg), iid; with a closed loop conditioned on closing
    xi = np.column_stack(
        [rng.normal(0.0, sigma_adjoin_m, (len(laid), 2)), rng.normal(0.0, sigma_adjoin_yaw_deg, len(laid))]
    )
    if close_loop:
        xi = _condition_on_closure(xi, laid, last, nom_c, sigma_adjoin_m, sigma_adjoin_yaw_deg)
    for i, c in enumerate(laid):
        p = c["parent"]
        if p is None:
            continue
        e = xi[i, :2]
        eyaw = xi[i, 2]
        dyaw_p = np.radians(tru_yaw[p] - nom_yaw[p])
        tru_c[i] = tru_c[p] + yaw_matrix(np.degrees(dyaw_p)) @ ((nom_c[i] - nom_c[p]) + e)
        tru_yaw[i] = tru_yaw[p] + (nom_yaw[i] - nom_yaw[p]) + eyaw

    surveyed = np.zeros(len(laid), dtype=bool)
    dotted_idx = [i for i, c in enumerate(laid) if c["kind"] == "dotted"]
    if n_surveyed:
        pick = (
            np.linspace(0, len(dotted_idx) - 1, int(n_surveyed) + 1)[:-1]
            if close_loop
            else np.linspace(0, len(dotted_idx) - 1, int(n_surveyed))
        )
        # spread evenly; shift off the first tile so the survey is not just the anchor
        pick = np.unique(
            np.round(pick + (len(dotted_idx) / (2 * n_surveyed) if close_loop else 0)).astype(int) % len(dotted_idx)
        )
        surveyed[[dotted_idx[i] for i in pick]] = True
    meas_c = nom_c.copy()
    meas_yaw = nom_yaw.copy()
    for i in np.flatnonzero(surveyed):
        meas_c[i] = tru_c[i] + rng.normal(0.0, sigma_survey_m, 2)
        meas_yaw[i] = tru_yaw[i] + rng.normal(0.0, sigma_survey_yaw_deg)

    nominal, true = [], []
    for i, c in enumerate(laid):
        adj = () if c["parent"] is None else (ids[c["parent"]],)
        if close_loop and i == last:
            adj = adj + (ids[0],)
        has_prior = bool(adj)
        sig_m = sigma_survey_m if surveyed[i] else (sigma_adjoin_m if has_prior else None)
        sig_y = sigma_survey_yaw_deg if surveyed[i] else (sigma_adjoin_yaw_deg if has_prior else None)
        common: dict[str, Any] = dict(
            id=ids[i],
            kind=c["kind"],
            steps=tuple(steps_of[i]),
            adjoins=adj,
            surveyed=bool(surveyed[i]),
            sigma_m=sig_m,
            sigma_yaw_deg=sig_y,
        )
        nominal.append(Placement(corner_m=tuple(meas_c[i]), yaw_deg=float(meas_yaw[i]), **common))
        true.append(Placement(corner_m=tuple(tru_c[i]), yaw_deg=float(tru_yaw[i]), **common))

    # cameras
    cx0, cy0 = image_centre_px(tuple(image_size_wh))
    photos = []
    cam_intr = {}
    pl_l, pl_w = target.pitch_length_m, target.pitch_width_m
    net_tmp = None
    centre_all = np.mean([[b[0] * L + L, b[1] * W + W] for b in blocks], axis=0)
    for k, b in enumerate(blocks):
        cid = f"cam{k // photos_per_camera:02d}" if photos_per_camera > 1 else None
        key = k // photos_per_camera
        if key not in cam_intr:
            cam_intr[key] = (
                f_mm * (1.0 + rng.normal(0.0, f_rel_std)) if f_rel_std else f_mm,
                float(rng.uniform(*kappa1_range_per_mm2)),
                (cx0 + rng.normal(0, pp_std_px), cy0 + rng.normal(0, pp_std_px)) if pp_std_px else (cx0, cy0),
                1.0 + rng.normal(0.0, sx_std) if sx_std else 1.0,
            )
        f_true, k1, pp, sx_true = cam_intr[key]
        # 4x4 grid of the block: dots at corner + (L/4 + a L/2, W/4 + b W/2)
        x0, y0 = b[0] * L + L / 4, b[1] * W + W / 4
        corners = [(0, 0), (3, 0), (0, 3), (3, 3)]
        if random_grid_order:
            ci, cj = corners[int(rng.integers(4))]
            swap = bool(rng.integers(2))
        else:
            ci, cj, swap = 0, 0, False
        sx_ = 1 if ci == 0 else -1
        sy_ = 1 if cj == 0 else -1
        origin = (x0 + ci * pl_l, y0 + cj * pl_w)
        col_step, row_step = (sx_ * pl_l, 0.0), (0.0, sy_ * pl_w)
        if swap:
            col_step, row_step = row_step, col_step
        grid = GridSpec(4, 4, origin, row_step, col_step)
        photo_name = f"cam{k:02d}" if n <= 100 else f"cam{k:04d}"
        ph_tmp = SyntheticPhoto(photo_name, cid or photo_name, k, grid, None, f_mm, None, None, k)  # type: ignore[arg-type]
        centre = np.array([b[0] * L + L, b[1] * W + W])
        if shape == "loop":
            outward = centre - centre_all
            if rng.random() < 0.4:
                outward = -outward
        else:
            outward = np.array([0.0, 1.0 if rng.random() < 0.5 else -1.0])
        outward = outward / max(np.linalg.norm(outward), 1e-9)
        if net_tmp is None:
            net_tmp = SyntheticNetwork(target, tuple(nominal), tuple(true), (ph_tmp,), sigma_px)
            placement_caches = {"_by_step": net_tmp._by_step, "_index": net_tmp._index}
        else:
            net_tmp = dataclasses.replace(net_tmp, photos=(ph_tmp,))
            net_tmp.__dict__.update(placement_caches)  # same placements: keep their caches
        P_true = net_tmp.true_world_points(0)
        centre = P_true[:, :2].mean(axis=0)  # aimed at where the tiles really lie
        cam = _camera_for_block(
            centre,
            outward,
            P_true,
            rng,
            height_range_m=height_range_m,
            distance_range_m=distance_range_m,
            f_mm=f_true,
            pixel_size_mm=pixel_size_mm,
            image_size_wh=image_size_wh,
            kappa1=k1,
            pp=pp,
            sx=sx_true,
        )
        uv = cam.project(P_true)
        noisy = uv + rng.normal(0.0, sigma_px, uv.shape) if sigma_px > 0 else uv.copy()
        photos.append(SyntheticPhoto(photo_name, cid or photo_name, k, grid, cam, f_mm, uv, noisy, k))

    closing_pairs = tuple((ids[a], ids[b]) for a, b in closing)
    n_loop = 0
    if close_loop:
        n_loop = len(laid)  # the chain t00 -> ... -> last, plus the closing adjoinment
    return SyntheticNetwork(target, tuple(nominal), tuple(true), tuple(photos), float(sigma_px), closing_pairs, n_loop)


def leapfrog_chain_site(
    n_cameras: int,
    *,
    seed: int,
    gap_choices: Sequence[int] = (1, 2),
    gap_p: Sequence[float] = (0.4, 0.6),
    **kwargs: Any,
) -> SyntheticNetwork:
    """A large survey laid like a real leapfrog through a building: one long OPEN chain.

    A serpentine (:func:`serpentine_blocks`) of ``n_cameras`` view blocks, each pair of
    consecutive blocks linked by 1 or 2 blank tiles (drawn with probabilities ``gap_p`` from
    ``gap_choices``), the last tile of each step kept for the next one: about 5.6 placements a
    camera (1,121 for 200 cameras, seed 1), a chain of ~5.6 n adjoinments with no loop and no survey,
    every photo its own 4x4 grid. ``kwargs`` go to :func:`simulated_site` (e.g. ``n_surveyed``).

    Args:
        n_cameras: cameras (one photo each).
        seed: int seed; the gaps come from ``default_rng([seed, 1])``, the site from ``seed``.
    """
    rng = np.random.default_rng([int(seed), 1])
    p = np.asarray(gap_p, dtype=float)
    gaps = rng.choice(np.asarray(gap_choices, dtype=int), size=max(int(n_cameras) - 1, 0), p=p / p.sum())
    return simulated_site(n_cameras, seed=seed, shape="serpentine", gap_cells=[int(g) for g in gaps], **kwargs)


def _condition_on_closure(xi, laid, last, nom_c, s_m, s_yaw_deg):
    """Condition iid adjoinment errors on the loop closing: the chain t0 -> ... -> last plus
    the closing adjoinment last -> t0 must compose to the identity (first order)::

        sum_i e_i + J sum_i theta_(i-1) d_i = 0,   sum_i eps_i = 0,   J = [[0, -1], [1, 0]]

    with e_i, eps_i the x-y and yaw errors of adjoinment i, d_i its nominal offset and
    theta_(i-1) the accumulated yaw before it. Row 0 of ``xi`` is used for the closing one.
    Gaussian conditioning on A xi = 0: xi - Sigma A^T (A Sigma A^T)^-1 A xi."""
    chain = [last]
    while laid[chain[-1]]["parent"] is not None:
        chain.append(laid[chain[-1]]["parent"])
    chain = chain[::-1]  # 0 ... last
    edges = [(chain[k], chain[k + 1]) for k in range(len(chain) - 1)] + [(last, chain[0])]
    rows = [0 if e == (last, chain[0]) else e[1] for e in edges]  # xi row of each edge
    n = len(edges)
    A = np.zeros((3, 3 * n))
    d = np.array([nom_c[b] - nom_c[a] for a, b in edges])
    Jd = np.column_stack([-d[:, 1], d[:, 0]])
    A[0, 0::3] = 1.0
    A[1, 1::3] = 1.0
    A[2, 2::3] = np.radians(1.0)
    # J d_k theta_(k-1), theta_(k-1) = sum_{m<k} eps_m: eps_m's coefficient is sum_{k>m} J d_k
    suffix = np.cumsum(Jd[::-1], axis=0)[::-1]
    A[0:2, 2::3] = np.radians(1.0) * np.vstack([suffix[1:], np.zeros((1, 2))]).T
    v = np.concatenate([xi[r] for r in rows])
    sig = np.tile([s_m**2, s_m**2, s_yaw_deg**2], n)
    SA = sig[:, None] * A.T
    v = v - SA @ np.linalg.solve(A @ SA, A @ v)
    out = xi.copy()
    for k, r in enumerate(rows):
        out[r] = v[3 * k : 3 * k + 3]
    return out


# ------------------------------------------------------------------------------------ faults
def _reproject(net: SyntheticNetwork, j: int, placements_true: Sequence[Placement], rng, sigma_px: float):
    tmp = dataclasses.replace(net, placements_true=tuple(placements_true))
    P = tmp.true_world_points(j)
    uv = net.photos[j].camera_true.project(P)
    return uv, uv + rng.normal(0.0, sigma_px, uv.shape)


def inject_knocked_tile(
    net: SyntheticNetwork,
    placement_id: str,
    *,
    from_step: int,
    offset_m: ArrayLike = (0.02, 0.0),
    yaw_deg: float = 0.5,
    seed: Seed = 0,
) -> SyntheticNetwork:
    """The tile of ``placement_id`` was knocked before the photos of ``from_step``: photos of
    that step and later see it moved by ``offset_m`` / ``yaw_deg`` (the survey is unchanged)."""
    rng = rng_from(seed)
    knocked = []
    for p in net.placements_true:
        if p.id == placement_id:
            p = dataclasses.replace(
                p, corner_m=(p.corner_m[0] + offset_m[0], p.corner_m[1] + offset_m[1]), yaw_deg=p.yaw_deg + yaw_deg
            )
        knocked.append(p)
    photos = list(net.photos)
    for j, ph in enumerate(photos):
        if ph.step >= from_step and placement_id in net.dot_placements(j):
            uv, noisy = _reproject(net, j, knocked, rng, net.sigma_px)
            photos[j] = dataclasses.replace(ph, points_px_true=uv, points_px=noisy)
    return dataclasses.replace(net, photos=tuple(photos))


def inject_relaid_photo(
    net: SyntheticNetwork, photo_name: str, *, sigma_m: float = 0.03, sigma_yaw_deg: float = 1.0, seed: Seed = 0
) -> SyntheticNetwork:
    """A photo of the wrong step: taken at another time, when the tiles in its view lay elsewhere
    (re-laid on the same nominal cells, each with an independent error of ``sigma_m`` /
    ``sigma_yaw_deg``), while the survey files it under its own step."""
    rng = rng_from(seed)
    j = next(i for i, ph in enumerate(net.photos) if ph.name == photo_name)
    mine = set(net.dot_placements(j))
    moved = []
    for p in net.placements_true:
        if p.id in mine:
            p = dataclasses.replace(
                p,
                corner_m=tuple(np.asarray(p.corner_m) + rng.normal(0, sigma_m, 2)),
                yaw_deg=p.yaw_deg + rng.normal(0, sigma_yaw_deg),
            )
        moved.append(p)
    uv, noisy = _reproject(net, j, moved, rng, net.sigma_px)
    photos = list(net.photos)
    photos[j] = dataclasses.replace(photos[j], points_px_true=uv, points_px=noisy)
    return dataclasses.replace(net, photos=tuple(photos))
