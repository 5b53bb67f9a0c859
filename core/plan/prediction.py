"""Predicted calibration accuracy from the plan alone (no photos): ``predict``.

The planned dots (nominal grid positions) are projected through the planned cameras and the
a-posteriori covariance is evaluated there with an assumed dot localisation sigma (Pedersini,
Sarti & Tubaro 1999, Eq. 15 for one view and Eq. 10 / A.5 for the network):

- per camera: the single-view covariance of its Tsai parameters (core.calib.tsai.coplanar_cramer_rao)
  and, when the survey has placements, the joint network covariance (core.calib.network_solver.
  predict_network), which adds the uncertainty of the tile placements;
- a floor map of the predicted back-projection error: for floor points a camera sees, the std
  of the point back-projected through the camera, propagated from the single-view covariance
  (``J C J^T`` with J the analytic Jacobian of the floor point w.r.t. the camera parameters).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..calib.tsai import coplanar_cramer_rao
from ..errors import InputError
from ..geometry.camera_model import N_CAMERA_PARAMS, TsaiCamera, d_uv_d_sx
from ..io.survey import Survey
from ..progress import ProgressFn

if TYPE_CHECKING:
    from ..calib.network.data import NetworkCovariance, NetworkPhoto

#: Default dot localisation std (px) for predictions: what our grid finder reaches on real-looking
#: renders (a few hundredths on clean ones) with a margin for focus and motion.
DEFAULT_SIGMA_PX = 0.1


@dataclass(frozen=True, eq=False)
class PhotoPrediction:
    name: str
    camera: TsaiCamera
    n_dots: int
    centre_std_m: np.ndarray  # (3,) single view
    f_std_mm: float
    network_centre_std_m: np.ndarray | None = None
    floor_points_m: np.ndarray | None = None  # (K, 2) sampled floor points it sees
    single_view_floor_std_mm: np.ndarray | None = None  # (K,) single-view back-projection error std there, per axis
    joint_dot_std_mm: float | None = None  # RMS length of the floor error at its grid dots (network)
    n_joint_dots: int = 0  # dots behind joint_dot_std_mm
    single_view_cov: np.ndarray | None = None  # (P, P) single-view covariance of its Tsai parameters (tsai order)


#: Deprecated alias of :class:`PhotoPrediction` (one planned photo's prediction), kept for old scripts.
CameraPrediction = PhotoPrediction


@dataclass(frozen=True, eq=False)
class Prediction:
    sigma_px: float
    photos: tuple[PhotoPrediction, ...]
    placements: tuple[dict, ...] = ()

    @property
    def cameras(self) -> tuple[PhotoPrediction, ...]:
        """Deprecated alias of :attr:`photos` (the same tuple; read-only), kept for old scripts."""
        return self.photos

    @property
    def joint_dot_std_rms_mm(self) -> float | None:
        """Predicted RMS length of the world error over every grid dot of every camera (the joint
        network's covariance; the figure ``calibrate`` / the demo measure against the truth)."""
        return pooled_rms([(c.joint_dot_std_mm, c.n_joint_dots) for c in self.photos if c.joint_dot_std_mm is not None])

    def to_dict(self) -> dict:
        cams = []
        for c in self.photos:
            d = {
                "name": c.name,
                "n_dots": c.n_dots,
                "position_m": c.camera.position_m.tolist(),
                "std": {"position_m": c.centre_std_m.tolist(), "f_mm": c.f_std_mm},
                "centre_std_mm": float(np.linalg.norm(c.centre_std_m) * 1000.0),
            }
            if c.network_centre_std_m is not None:
                d["network_std"] = {"position_m": c.network_centre_std_m.tolist()}
                d["network_centre_std_mm"] = float(np.linalg.norm(c.network_centre_std_m) * 1000.0)
            if c.joint_dot_std_mm is not None:
                d["network_world_std_mm"] = c.joint_dot_std_mm
            if c.single_view_floor_std_mm is not None and len(c.single_view_floor_std_mm):
                d["floor_error_std_mm"] = {
                    "median": float(np.median(c.single_view_floor_std_mm)),
                    "p90": float(np.percentile(c.single_view_floor_std_mm, 90)),
                }
            cams.append(d)
        out = {
            "format": "domino-prediction/1",
            "sigma_px": self.sigma_px,
            "cameras": cams,
            "placements": list(self.placements),
        }
        if self.joint_dot_std_rms_mm is not None:
            out["world_std_rms_mm"] = self.joint_dot_std_rms_mm
        return out


def floor_point_jacobian(cam: TsaiCamera, uv_px: np.ndarray, n_params: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixels back-projected onto the floor (z = 0) and their analytic Jacobian w.r.t. the camera.

    The floor point ``X(p)`` of a pixel ``uv`` solves ``project(X, p) = uv``; differentiating,
    ``dX/dp = -(d uv / d X)^-1 d uv / d p`` with both Jacobians from the camera kernel's batched
    projection (:func:`core.geometry.camera_model.project_points`) at the back-projected point: the
    parameters in :data:`core.geometry.camera_model.CAMERA_PARAM_NAMES` order, the rotation a left
    perturbation (the frame of every camera covariance), the first ``n_params`` of them.

    Args:
        cam: the camera.
        uv_px: (N, 2) pixels.
        n_params: how many camera parameters (10: kappa2 left out; 11; 12: then Tsai's sx, the
            joint solve's camera covariance, whose column ``d u / d sx = (u - Cx) / sx`` the kernel
            does not hold as a parameter).

    Returns:
        (floor XY (K, 2) m, d XY / d parameters (K, 2, n_params) m per unit) for the K pixels that
        reach the floor (in front of the camera, inside the lens's fold), in their order.
    """
    X = cam.backproject_to_plane(uv_px)
    X = X[np.all(np.isfinite(X), axis=1)]
    proj = cam.project_with_jacobian(X)
    assert proj.d_uv_d_camera is not None  # project_with_jacobian computes it
    A = proj.d_uv_d_point[:, :, :2]  # (K, 2, 2) d uv / d (x, y) on the floor
    d_cam = proj.d_uv_d_camera[:, :, : min(n_params, N_CAMERA_PARAMS)]
    if n_params > N_CAMERA_PARAMS:  # sx: u = sx x_d / dx' + Cx
        d_cam = np.concatenate([d_cam, d_uv_d_sx(proj.uv_px, cam.principal_point_px[0], cam.sx)], axis=2)
    with np.errstate(invalid="ignore"):
        J = -np.linalg.solve(A, d_cam)
    keep = np.all(np.isfinite(J), axis=(1, 2))
    return X[keep, :2], J[keep]


def backprojection_std_mm(
    cam: TsaiCamera, C: np.ndarray, n_params: int, uv_px: np.ndarray, *, per_axis: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """Back-projection error std (mm) of pixels ``uv_px`` given the camera covariance C.

    ``J C J^T`` with J the analytic Jacobian of the floor point w.r.t. the camera parameters
    (:func:`floor_point_jacobian`). ``per_axis``: the std along x and y (RMS of the two,
    sqrt(trace / 2): the error maps); False: the RMS of the error's length, sqrt(trace), what a
    measured |error| on the floor is compared with.

    Args:
        cam: the camera.
        C: (n_params, n_params) its covariance, :data:`CAMERA_PARAM_NAMES` order (left rotation).
        n_params: the parameters C covers (its first ones).
        uv_px: (N, 2) pixels.

    Returns:
        (floor XY (K, 2) m, std (K,) mm) for the pixels that reach the floor.
    """
    base, J = floor_point_jacobian(cam, np.asarray(uv_px, dtype=float).reshape(-1, 2), n_params)
    trace = np.einsum("nik,nik->n", J @ np.asarray(C, dtype=float)[:n_params, :n_params], J)
    return base, np.sqrt(np.maximum(trace / (2.0 if per_axis else 1.0), 0.0)) * 1000.0


def pooled_rms(pairs: Iterable[tuple[float | None, int]]) -> float | None:
    """RMS over all items of per-group (RMS, count) pairs; None when there are no items."""
    kept = [(float(v), int(k)) for v, k in pairs if k]  # type: ignore[arg-type]  # a group with items has an RMS
    n = sum(k for _, k in kept)
    return float(np.sqrt(sum(v**2 * k for v, k in kept) / n)) if n else None


def joint_dot_std_by_photo_mm(photos: Sequence[NetworkPhoto], cov: NetworkCovariance) -> list[tuple[float, int]]:
    """Per photo: (predicted RMS length of the floor error over its grid dots, mm; number of dots),
    from the network covariance ``cov`` (``network_solver.NetworkCovariance``, photos in its order),
    at the dots' planned image positions through each photo's ``initial_camera``."""
    assert cov.camera_cov is not None  # a network covariance holds the cameras' blocks
    out = []
    for j, ph in enumerate(photos):
        cam = ph.initial_camera
        assert ph.grid is not None  # planned photos see a grid
        uv = cam.project(ph.grid.points_world_m())
        uv = uv[np.all(np.isfinite(uv), axis=1)]
        _, std = backprojection_std_mm(cam, cov.camera_cov[j], len(cov.camera_cov[j]), uv, per_axis=False)
        out.append((float(np.sqrt(np.mean(std**2))) if len(std) else float("nan"), len(std)))
    return out


def predict_survey(
    survey: Survey, sigma_px: float = DEFAULT_SIGMA_PX, *, floor_samples: int = 32, progress: ProgressFn | None = None
) -> Prediction:
    """Predicted accuracy of every camera of a planned survey (see the module docstring)."""
    from .. import progress as progress_mod

    planned: dict[str, TsaiCamera] = {}
    for i, c in enumerate(survey.photos):
        cam = c.planned_camera()
        if cam is None:
            raise InputError(
                "predict needs the planned camera: give position_hint_m and look_at_m (the plan command writes both)",
                path=survey.path,
                field=f"cameras[{i}].look_at_m",
            )
        if c.grid is None:
            raise InputError("predict needs the grid the camera will see", path=survey.path, field=f"cameras[{i}].grid")
        planned[c.name] = cam
    net_std, net_world = {}, {}
    placements_out: list[dict] = []
    if survey.placements:
        from ..calib.network_solver import NetworkPhoto, NetworkProblem, predict_network

        photos = tuple(
            NetworkPhoto(
                name=c.name,
                initial_camera=planned[c.name],
                grid=c.grid,
                step=c.step,
                camera_id=c.physical_camera_id,
                focal_length_mm=c.focal_length_mm,
                fit_principal_point=c.fit_principal_point,
                principal_point_std_px=c.principal_point_std_px,
                fixed_pose=c.fixed_pose,  # a fixed camera's photos share its pose, as in the plan
                lens_model=c.lens_model,
            )
            for c in survey.photos
        )
        cov = predict_network(
            NetworkProblem(photos=photos, placements=tuple(survey.placements), target=survey.target), sigma_px
        )
        net_std = {n: cov.camera_centre_std_m[j] for j, n in enumerate(cov.photo_names)}
        net_world = dict(zip(cov.photo_names, joint_dot_std_by_photo_mm(photos, cov)))
        placements_out = [
            {"id": pid, "std_xy_m": cov.placement_std_m[q].tolist(), "std_yaw_deg": float(cov.placement_std_yaw_deg[q])}
            for q, pid in enumerate(cov.placement_ids)
        ]
    out = []
    for i, c in enumerate(survey.photos):
        progress_mod.call(progress, i, len(survey.photos), f"{c.name}: predicting")
        cam = planned[c.name]
        assert c.grid is not None  # a planned survey's photos see grids
        P = c.grid.points_world_m()
        C, names, C_centre = coplanar_cramer_rao(cam, P, sigma_px, fit_principal_point=c.fit_principal_point)
        w, h = cam.image_size_wh
        uu, vv = np.meshgrid(np.linspace(0, w - 1, floor_samples), np.linspace(0, h - 1, floor_samples))
        floor_xy, floor_std = backprojection_std_mm(cam, C, len(names), np.column_stack([uu.ravel(), vv.ravel()]))
        world, n_world = net_world.get(c.name, (None, 0))
        out.append(
            PhotoPrediction(
                c.name,
                cam,
                len(P),
                np.sqrt(np.diag(C_centre)),
                float(np.sqrt(C[6, 6])),
                net_std.get(c.name),
                floor_xy,
                floor_std,
                world,
                n_world,
                single_view_cov=C,
            )
        )
    return Prediction(float(sigma_px), tuple(out), tuple(placements_out))


def error_map_image(
    prediction: Prediction,
    *,
    px_per_m: float = 40.0,
    max_std_mm: float | None = None,
    floor_m: np.ndarray | None = None,
    walls_m: np.ndarray | None = None,
) -> np.ndarray:
    """BGR floor map of the predicted back-projection error (best camera at each point): drawn by
    :func:`core.report.maps.prediction_map_figure` (viridis, mm colour bar, axes, placed labels)."""
    from ..report.maps import prediction_map_figure

    return prediction_map_figure(
        prediction, px_per_m=px_per_m, max_std_mm=max_std_mm, floor_m=floor_m, walls_m=walls_m
    ).image
