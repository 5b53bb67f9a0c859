"""Synthetic multi-view surveys with truth: one camera and many photos, stereo rigs, boards moved by hand.

Pedersini, Sarti & Tubaro 1999's multi-view settings on a printed sheet of dots (the real photos'
target: 4 x 3 dark squares, 60 mm pitch, docs/file_format.md), each with its exact truth:

- :func:`hand_held_views`: one camera (one ``camera_id``) photographing a static sheet from many
  hand-held poses (MVSC); with ``boards=True`` the same photos described as a board moved in front
  of the camera (every photo its own ``board_pose``).
- :func:`stereo_rig_views`: cameras fixed on a rig (``camera_id`` per camera, ``fixed_pose``) and a
  board moved to a new pose for every simultaneous set of photos (``board_pose`` per set: MVMC).

Lenses are Tsai's model with an optional second radial term (``kappa2_per_mm4``);
:data:`SONY_LIKE` and :data:`BUMBLEBEE_LIKE` are close to the two real cameras of the test data
(BoofCV's calibrations converted to Tsai's inverse model). Every photo shows the whole grid with a
margin. A survey of boards only has the first board pose as its world frame, so the truth is
expressed in that frame. All randomness comes from the explicit seed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ...geometry.camera_model import TsaiCamera
from ...geometry.transforms import look_at_cv, rotvec_to_matrix
from ...target import GridSpec
from .views import add_pixel_noise, rng_from

if TYPE_CHECKING:
    from collections.abc import Mapping

    from ...hints import Seed


@dataclass(frozen=True)
class Lens:
    """A camera's intrinsics (Tsai's model).

    Attributes:
        f_mm: focal length, mm.  kappa1_per_mm2, kappa2_per_mm4: radial terms.
        principal_point_px: (Cx, Cy), px.  pixel_size_mm: (dx', dy), mm.  image_size_wh: (W, H), px.
        sx: pixel aspect (Tsai's horizontal scale factor, fx / fy; 1 = square pixels, which our
            solvers assume).
        decentering_px: (p1, p2) of Brown's decentering (tangential) field on the offset from the
            principal point normalised by the half-diagonal, px at the half-diagonal, added to the
            projected dots (:meth:`observe`); no lens model of ours has it.
    """

    f_mm: float
    kappa1_per_mm2: float
    kappa2_per_mm4: float
    principal_point_px: tuple[float, float]
    pixel_size_mm: tuple[float, float] = (0.0074, 0.0074)
    image_size_wh: tuple[int, int] = (640, 480)
    sx: float = 1.0
    decentering_px: tuple[float, float] = (0.0, 0.0)

    def observe(self, camera: TsaiCamera, points_world_m: np.ndarray) -> np.ndarray:
        """(N, 2) pixels of world points through ``camera`` (this lens), with the decentering field."""
        uv = camera.project(points_world_m)
        p1, p2 = self.decentering_px
        if p1 or p2:
            R = 0.5 * float(np.hypot(*self.image_size_wh))
            x, y = ((uv - np.asarray(self.principal_point_px, float)) / R).T
            r2 = x * x + y * y
            uv = uv + np.column_stack([2 * p1 * x * y + p2 * (r2 + 2 * x * x), p1 * (r2 + 2 * y * y) + 2 * p2 * x * y])
        return uv

    def camera(self, R_cam_world: np.ndarray, t_cam_world_m: np.ndarray) -> TsaiCamera:
        return TsaiCamera(
            f_mm=self.f_mm,
            kappa1_per_mm2=self.kappa1_per_mm2,
            kappa2_per_mm4=self.kappa2_per_mm4,
            principal_point_px=self.principal_point_px,
            sx=self.sx,
            pixel_size_mm=self.pixel_size_mm,
            image_size_wh=self.image_size_wh,
            R_cam_world=R_cam_world,
            t_cam_world_m=t_cam_world_m,
        )

    @property
    def f_px(self) -> float:
        return self.f_mm / self.pixel_size_mm[0]


#: A compact camera like the Sony DSC-HX5V of the test data (fx 703 px, radial -0.25 / +0.035 in
#: BoofCV's model, about 0.25 / 0.15 in Tsai's inverse model on the normalised radius).
SONY_LIKE = Lens(5.2, 0.0092, 2.0e-4, (324.3, 239.4))
#: A wide lens with strong barrel distortion like the Bumblebee2 of the test data (fx 529 px, radial
#: -0.37 / +0.19 in BoofCV's model).
BUMBLEBEE_LIKE = Lens(3.915, 0.0241, 9.4e-4, (315.1, 246.4))


def sheet_grid(rows: int = 4, cols: int = 3, pitch_m: float = 0.06) -> GridSpec:
    """The printed sheet's grid in its own frame: dot (r, c) at (c pitch, r pitch), z = 0."""
    return GridSpec(rows, cols, (0.0, 0.0), (0.0, pitch_m), (pitch_m, 0.0))


@dataclass(frozen=True, eq=False)
class RigPhoto:
    """One synthetic photo.

    Attributes:
        name: photo name.  camera_id: physical camera.  fixed_pose: the camera did not move.
        board_pose: the board its grid lies on (None: the world / a static sheet).
        grid: the grid in its frame (the board's, or the world's).
        camera_true: the true camera in the WORLD frame.
        camera_in_frame: the true camera relative to the grid's frame (board or world).
        points_px_true: (N, 2) exact projections, grid (r, c) order.  points_px: with noise.
    """

    name: str
    camera_id: str
    fixed_pose: bool
    board_pose: str | None
    grid: GridSpec
    camera_true: TsaiCamera
    camera_in_frame: TsaiCamera
    points_px_true: np.ndarray
    points_px: np.ndarray


@dataclass(frozen=True, eq=False)
class RigTruth:
    """A synthetic multi-view survey and its truth.

    Attributes:
        photos: the photos in file order.
        lenses: {camera_id: Lens}.
        board_poses: {board id: (R_world_board, t_world_board_m)} (the first is the world frame
            when every photo is on a board).
        sigma_px: the pixel noise per axis.
        dot_size_m: the sheet's dot side.
    """

    photos: tuple[RigPhoto, ...]
    lenses: dict
    board_poses: dict = field(default_factory=dict)
    sigma_px: float = 0.1
    dot_size_m: float = 0.03

    def survey_dict(
        self,
        *,
        pixel_size: bool = True,
        lens_model: str | None = None,
        fixed_pose: bool = True,
        boards: bool = True,
        points_px: Mapping[str, np.ndarray] | None = None,
        fit_principal_point: bool = False,
    ) -> dict:
        """A domino-survey/1 dict with the measured dots (``points_px`` in grid order).

        Args:
            pixel_size: write ``pixel_size_mm`` (False: left out, the solve works in pixel units).
            lens_model: write ``lens_model`` on every photo (None: left out, the default kappa1).
            fixed_pose: write ``fixed_pose`` where the truth has it.
            boards: write ``board_pose`` where the truth has it.
            points_px: {photo name: (N, 2)} instead of the noisy measurements (e.g. permuted).
            fit_principal_point: write ``fit_principal_point: true`` on every photo.
        """
        sheet = self.photos[0].grid
        pitch = float(np.hypot(*sheet.row_step_m))
        cams = []
        for ph in self.photos:
            lens = self.lenses[ph.camera_id]
            uv = ph.points_px if points_px is None else np.asarray(points_px[ph.name], float)
            d: dict = {
                "name": ph.name,
                "camera_id": ph.camera_id,
                "points_px": [[float(a), float(b)] for a, b in uv],
                "image_size_px": list(lens.image_size_wh),
                "grid": ph.grid.to_dict(),
            }
            if pixel_size:
                d["pixel_size_mm"] = list(lens.pixel_size_mm)
            if lens_model is not None:
                d["lens_model"] = lens_model
            if fit_principal_point:
                d["fit_principal_point"] = True
            if fixed_pose and ph.fixed_pose:
                d["fixed_pose"] = True
            if boards and ph.board_pose is not None:
                d["board_pose"] = ph.board_pose
            cams.append(d)
        return {
            "format": "domino-survey/1",
            "target": {
                "tile_length_m": 2 * pitch,
                "tile_width_m": 2 * pitch,
                "dot_size_m": self.dot_size_m,
                "dot_polarity": "dark",
            },
            "cameras": cams,
        }


def _inv(R: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return R.T, -R.T @ t


def _random_view_of_sheet(rng, lens: Lens, grid: GridSpec, *, distance_m, elevation_deg, margin_px, tries=500):
    """(R_cam_sheet, t_cam_sheet) of a camera that sees the whole grid inside the margin."""
    pts = grid.points_world_m()
    centre = pts.mean(axis=0)
    w, h = lens.image_size_wh
    for _ in range(tries):
        d = rng.uniform(*distance_m)
        el, az = np.radians(rng.uniform(*elevation_deg)), rng.uniform(0.0, 2 * np.pi)
        look = centre + np.array([rng.normal(0, 0.01), rng.normal(0, 0.01), 0.0])
        pos = look + d * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        R, t = look_at_cv(pos, look, float(rng.uniform(-40.0, 40.0)))
        uv = lens.camera(R, t).project(pts)
        if np.all(np.isfinite(uv)) and np.all(
            (uv[:, 0] > margin_px) & (uv[:, 0] < w - margin_px) & (uv[:, 1] > margin_px) & (uv[:, 1] < h - margin_px)
        ):
            return R, t
    raise RuntimeError("no camera pose sees the whole grid: widen the distance or elevation range")


def hand_held_views(
    seed: Seed,
    *,
    n_photos: int = 14,
    lens: Lens = SONY_LIKE,
    grid: GridSpec | None = None,
    sigma_px: float = 0.1,
    boards: bool = False,
    distance_m: tuple[float, float] = (0.28, 0.5),
    elevation_deg: tuple[float, float] = (45.0, 80.0),
    margin_px: float = 15.0,
    camera_id: str = "cam",
) -> RigTruth:
    """One hand-held camera photographing one sheet (the world frame) from ``n_photos`` poses.

    With ``boards`` the same images are described the other way round: the camera stood still
    (``fixed_pose``) and the sheet was a board moved by hand, every photo its own ``board<NN>``;
    the world frame is then the first board pose (the relative motion, hence every image, is the
    same).
    """
    rng = rng_from(seed)
    grid = grid or sheet_grid()
    photos, board_poses = [], {}
    R0 = t0 = None
    for k in range(n_photos):
        R, t = _random_view_of_sheet(
            rng, lens, grid, distance_m=distance_m, elevation_deg=elevation_deg, margin_px=margin_px
        )
        in_frame = lens.camera(R, t)
        uv = lens.observe(in_frame, grid.points_world_m())
        name = f"frame{k + 1:02d}"
        board = f"board{k + 1:02d}" if boards else None
        if boards:
            # the world is board 1's frame; the camera stood at photo 1's pose and board k is where
            # the camera's view of it puts it
            if R0 is None:
                R0, t0 = R, t
            Rw, tw = _inv(R0, t0)  # T_world_cam (the camera at photo 0's pose, never moving)
            board_poses[board] = (Rw @ R, Rw @ t + tw)
            world = lens.camera(R0, t0)
        else:
            world = in_frame
        photos.append(
            RigPhoto(name, camera_id, boards, board, grid, world, in_frame, uv, add_pixel_noise(uv, sigma_px, rng))
        )
    return RigTruth(tuple(photos), {camera_id: lens}, board_poses, sigma_px)


def stereo_rig_views(
    seed: Seed,
    *,
    n_poses: int = 6,
    lenses: Sequence[Lens] = (BUMBLEBEE_LIKE, BUMBLEBEE_LIKE),
    camera_ids: Sequence[str] = ("left", "right"),
    baseline_m: float = 0.12,
    rig_rotation_deg: float = 0.5,
    grid: GridSpec | None = None,
    sigma_px: float = 0.1,
    distance_m: tuple[float, float] = (0.3, 0.55),
    elevation_deg: tuple[float, float] = (45.0, 80.0),
    margin_px: float = 15.0,
    pose_prefix: str = "pair",
) -> RigTruth:
    """Cameras fixed side by side on a rig (spaced ``baseline_m`` along the first camera's x axis,
    each turned by up to ``rig_rotation_deg``) and a board moved to ``n_poses`` poses, every pose
    photographed by every camera at once (photos ``<camera_id><NN>``, board ``<pose_prefix><NN>``).
    The world frame is the first board pose."""
    rng = rng_from(seed)
    grid = grid or sheet_grid()
    pts = grid.points_world_m()
    n_cam = len(camera_ids)
    # the rig: camera i from camera 0, T_i0 = (R_i0, t_i0); camera i's centre at baseline * i along x0
    rig = [(np.eye(3), np.zeros(3))]
    for i in range(1, n_cam):
        R_i0 = rotvec_to_matrix(np.radians(rng.normal(0.0, rig_rotation_deg, 3)))
        c_i = np.array([baseline_m * i, rng.normal(0, 0.002), rng.normal(0, 0.002)])  # in camera 0's frame
        rig.append((R_i0, -R_i0 @ c_i))
    photos_by_pose, board_poses = [], {}
    T0 = None
    for k in range(n_poses):
        for _ in range(500):
            R, t = _random_view_of_sheet(
                rng, lenses[0], grid, distance_m=distance_m, elevation_deg=elevation_deg, margin_px=margin_px
            )
            views = [(Ri @ R, Ri @ t + ti) for Ri, ti in rig]  # T_i_board = T_i0 T_0_board
            ok = True
            for (Rv, tv), lens in zip(views, lenses):
                uv = lens.camera(Rv, tv).project(pts)
                w, h = lens.image_size_wh
                ok &= bool(
                    np.all(np.isfinite(uv))
                    and np.all((uv[:, 0] > margin_px) & (uv[:, 0] < w - margin_px))
                    and np.all((uv[:, 1] > margin_px) & (uv[:, 1] < h - margin_px))
                )
            if ok:
                break
        else:
            raise RuntimeError("no board pose is seen whole by every camera of the rig: widen the ranges")
        if T0 is None:
            T0 = (R, t)
        Rw, tw = _inv(*T0)  # T_world_cam0 (camera 0 at its one pose)
        bid = f"{pose_prefix}{k + 1:02d}"
        board_poses[bid] = (Rw @ R, Rw @ t + tw)
        photos_by_pose.append((bid, views))
    photos = []
    for i, (cid, lens) in enumerate(zip(camera_ids, lenses)):
        Ri, ti = rig[i]
        assert T0 is not None  # set by the first board pose
        world = lens.camera(Ri @ T0[0], Ri @ T0[1] + ti)  # T_i_world = T_i0 T_0_world (world = board 0)
        for k, (bid, views) in enumerate(photos_by_pose):
            in_frame = lens.camera(*views[i])
            uv = lens.observe(in_frame, pts)
            photos.append(
                RigPhoto(
                    f"{cid}{k + 1:02d}", cid, True, bid, grid, world, in_frame, uv, add_pixel_noise(uv, sigma_px, rng)
                )
            )
    return RigTruth(tuple(photos), dict(zip(camera_ids, lenses)), board_poses, sigma_px)
