"""Scoring a calibration against ground truth (synthetic sites, the demo, benchmarks).

World error (the figure that matters for a camera network): the TRUE dot positions are projected
through the TRUE camera (where the dots really appear in the photo), back-projected through the
ESTIMATED camera onto the dots' plane, and compared with the true positions. This is an error
against truth; Olsen & Hoover's 4.3 mm is a residual against the coordinates used for calibration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.camera_model import TsaiCamera


def world_errors_mm(est: TsaiCamera, true: TsaiCamera, points_world_m: np.ndarray) -> np.ndarray:
    """|back-projected - true| (mm) for true points (N, 3) that the true camera images inside its frame."""
    W = np.asarray(points_world_m, dtype=float).reshape(-1, 3)
    uv = true.project(W)
    w, h = true.image_size_wh
    keep = (
        np.all(np.isfinite(uv), axis=1)
        & (uv[:, 0] >= -0.5)
        & (uv[:, 0] <= w - 0.5)
        & (uv[:, 1] >= -0.5)
        & (uv[:, 1] <= h - 0.5)
    )
    uv, W = uv[keep], W[keep]
    if not len(W):
        return np.zeros(0)
    c = est.position_m
    d = est.pixel_rays_world(uv)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (W[:, 2] - c[2]) / d[:, 2]
    X = c + d * np.where(s > 0, s, np.nan)[:, None]
    e = np.linalg.norm(X - W, axis=1) * 1000.0
    return e[np.isfinite(e)]


@dataclass(frozen=True)
class CameraScore:
    name: str
    centre_error_mm: float
    centre_std_mm: float | None  # predicted (a-posteriori) std of the centre, RMS over axes
    world_error_mean_mm: float
    world_error_max_mm: float
    f_error_rel: float
    world_error_rms_mm: float = float("nan")
    joint_dot_std_mm: float | None = (
        None  # predicted RMS floor error length over the dots (the result covariance: joint when solved jointly)
    )


def per_dot_joint_std_mm(
    est: TsaiCamera, camera_cov: np.ndarray, true: TsaiCamera, points_world_m: np.ndarray
) -> np.ndarray:
    """Predicted RMS length (mm) of the floor error at the true dots' image positions (the figure
    :func:`world_errors_mm` measures), propagated from the camera's (10, 10) covariance
    (core.pipeline.CAMERA_COV_NAMES order)."""
    from ..plan.prediction import backprojection_std_mm

    uv = true.project(np.asarray(points_world_m, dtype=float).reshape(-1, 3))
    uv = uv[np.all(np.isfinite(uv), axis=1)]
    return backprojection_std_mm(est, camera_cov, len(camera_cov), uv, per_axis=False)[1] if len(uv) else np.zeros(0)


def score_cameras(
    estimated: dict, std_by_name: dict, truth_cameras: dict, truth_points: dict, camera_cov_by_name: dict | None = None
) -> list[CameraScore]:
    """Per-camera scores for the cameras present in both ``estimated`` and ``truth_cameras``.

    ``std_by_name``: {name: result ``std`` block} (position_m std in m); ``camera_cov_by_name``:
    {name: (10, 10) camera covariance} for the predicted world error.
    """
    out = []
    for name, est in estimated.items():
        true = truth_cameras.get(name)
        if true is None:
            continue
        e = world_errors_mm(est, true, truth_points.get(name, np.zeros((0, 3))))
        std = std_by_name.get(name, {}).get("position_m")
        C = (camera_cov_by_name or {}).get(name)
        wstd = None
        if C is not None:
            ps = per_dot_joint_std_mm(est, C, true, truth_points.get(name, np.zeros((0, 3))))
            wstd = float(np.sqrt(np.mean(ps**2))) if len(ps) else None
        out.append(
            CameraScore(
                name,
                float(np.linalg.norm(est.position_m - true.position_m) * 1000.0),
                float(np.linalg.norm(std) * 1000.0) if std is not None else None,
                float(e.mean()) if len(e) else float("nan"),
                float(e.max()) if len(e) else float("nan"),
                est.f_mm / true.f_mm - 1.0,
                float(np.sqrt(np.mean(e**2))) if len(e) else float("nan"),
                wstd,
            )
        )
    return out
