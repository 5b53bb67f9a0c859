"""The calibration pipeline: survey -> dots -> correspondences -> Tsai per camera -> joint solve.

:func:`calibrate_survey` is what the ``calibrate`` command, the Blender operators and the demo
call. It never raises for one camera's failure: that camera gets ``status = "failed"`` and an
``error`` sentence, and the rest are solved. It raises :class:`InputError` only for bad input.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from . import progress as progress_mod
from .calib.correspondences import Correspondences, direct_correspondences, resolve_grid_correspondences
from .calib.tsai import TsaiOptions, TsaiResult, calibrate_coplanar, calibrate_points
from .errors import DominoError, InputError
from .geometry.camera_model import CAMERA_PARAM_NAMES, TsaiCamera
from .geometry.conventions import blender_matrix_world_from_cv
from .io.survey import RESULT_FORMAT, Survey, SurveyCamera


@dataclass(frozen=True)
class PipelineOptions:
    """Options of :func:`calibrate_survey`.

    Attributes:
        polarity: grid finder dot polarity override (None: the survey's, else auto).
        sigma_px: dot localisation std (px) for the covariance; None: the survey's, else estimated.
        joint: solve cameras and placements jointly when the survey has placements.
        f_prior_rel_std: relative std of the weak lens prior from ``focal_length_mm`` (None: no prior).
    """

    polarity: str | None = None
    sigma_px: float | None = None
    joint: bool = True
    f_prior_rel_std: float | None = None


@dataclass(frozen=True, eq=False)
class CameraOutcome:
    """Everything known about one survey camera after the pipeline."""

    name: str
    survey_camera: SurveyCamera
    status: str  # "ok" | "failed"
    error: str | None = None
    points_px: np.ndarray | None = None  # (rows*cols, 2) finder / given order, NaN = not seen
    detection: object | None = None  # GridDetection when the finder ran
    correspondences: Correspondences | None = None
    tsai: TsaiResult | None = None  # per-camera solve
    camera: TsaiCamera | None = None  # final camera (joint when solved jointly)
    std: dict = field(default_factory=dict)
    camera_cov: np.ndarray | None = None  # (10, 10) in core.calib.tsai order (see tsai_camera_cov)
    rms_px: float | None = None
    max_px: float | None = None
    n_points: int = 0


@dataclass(frozen=True, eq=False)
class PipelineRun:
    """The outcome of :func:`calibrate_survey`: per-camera outcomes, the joint solve, the result JSON."""

    survey: Survey
    cameras: tuple[CameraOutcome, ...]
    network: object | None
    result: dict
    time_s: float


def _points_for(cam: SurveyCamera, opts: PipelineOptions, survey: Survey):
    """(points_px in the survey's or the finder's order, detection or None, given_order: bool)."""
    if cam.points_px is not None:
        return cam.points_px, None, True
    from .detect.grid_finder import GridFinderOptions, find_grid, load_image

    image = load_image(cam.image_path)
    h, w = image.shape[:2]
    if (w, h) != tuple(cam.image_size_wh):
        raise InputError(
            f"the photo is {w}x{h} px but image_size_px says {cam.image_size_wh[0]}x"
            f"{cam.image_size_wh[1]}: fix image_size_px (or use the full-size photo)",
            path=survey.path,
            field=f"cameras[{survey.cameras.index(cam)}].image_size_px",
        )
    polarity = opts.polarity or cam.dot_polarity or survey.target.dot_polarity or "auto"
    det = find_grid(
        image, cam.grid.rows, cam.grid.cols, options=GridFinderOptions(polarity=polarity, target=survey.target)
    )
    return (det.points_px if det.found else None), det, False


def _tsai_options(
    cam: SurveyCamera, opts: PipelineOptions, sigma_px: float | None, *, require_above_plane: bool
) -> TsaiOptions:
    prior = None
    if opts.f_prior_rel_std and cam.focal_length_mm:
        prior = opts.f_prior_rel_std * cam.focal_length_mm
    return TsaiOptions(
        f_guess_mm=cam.focal_length_mm,
        f_prior_std_mm=prior,
        principal_point_px=cam.principal_point_px,
        fit_principal_point=cam.fit_principal_point,
        kappa1_guess_per_mm2=cam.kappa1_per_mm2 or 0.0,
        sigma_px=sigma_px,
        require_above_plane=require_above_plane,
    )


def calibrate_camera(cam: SurveyCamera, survey: Survey, opts: PipelineOptions = PipelineOptions()) -> CameraOutcome:
    """Find the grid (or take the given points), resolve correspondences and solve Tsai for one camera."""
    sigma = opts.sigma_px if opts.sigma_px is not None else survey.sigma_px
    try:
        pts, det, given_order = _points_for(cam, opts, survey)
        if pts is None:
            return CameraOutcome(cam.name, cam, "failed", error=f"grid not found: {det.reason}", detection=det)
        if cam.points_world_m is not None:
            corr = direct_correspondences(cam.points_world_m, pts)
        elif given_order:
            corr = direct_correspondences(cam.grid.points_world_m(), pts)
            rc = cam.grid.indices_rc()[corr.finder_idx]
            corr = Correspondences(corr.points_world_m, corr.points_px, rc, corr.finder_idx, "given", "given", {}, None)
        else:
            corr = resolve_grid_correspondences(
                cam.grid,
                pts,
                image_size_wh=cam.image_size_wh,
                pixel_size_mm=cam.pixel_size_mm,
                f_guess_mm=cam.focal_length_mm,
                principal_point_px=cam.principal_point_px,
                position_hint_m=cam.position_hint_m,
                leftmost_dot_rc=cam.leftmost_dot_rc,
            )
        # given (r, c) order: a mirrored grid spec must be reported, not solved below the floor
        topts = _tsai_options(cam, opts, sigma, require_above_plane=given_order and cam.grid is not None)
        z = corr.points_world_m[:, 2]
        solve = calibrate_coplanar if np.ptp(z) < 1e-9 else calibrate_points
        res = solve(
            corr.points_world_m,
            corr.points_px,
            image_size_wh=cam.image_size_wh,
            pixel_size_mm=cam.pixel_size_mm,
            options=topts,
        )
    except InputError:
        raise
    except DominoError as exc:
        return CameraOutcome(cam.name, cam, "failed", error=str(exc))
    return CameraOutcome(
        cam.name,
        cam,
        "ok",
        points_px=pts,
        detection=det,
        correspondences=corr,
        tsai=res,
        camera=res.camera,
        std=res.std_dict(),
        camera_cov=tsai_camera_cov(res),
        rms_px=res.rms_px,
        max_px=res.max_px,
        n_points=res.n_points,
    )


#: The camera kernel's parameter order, the layout of every (10, 10) camera covariance.
CAMERA_COV_NAMES = CAMERA_PARAM_NAMES


def tsai_camera_cov(res: TsaiResult) -> np.ndarray:
    """A single-view solve's covariance as (10, 10) in CAMERA_COV_NAMES order (zeros where held fixed)."""
    idx = [CAMERA_COV_NAMES.index(n) for n in res.param_names]
    C = np.zeros((10, 10))
    C[np.ix_(idx, idx)] = res.covariance
    return C


def camera_result_dict(o: CameraOutcome) -> dict:
    """One ``cameras[i]`` entry of the result JSON (CONTRACT.md)."""
    c = o.survey_camera
    d: dict = {"name": o.name, "status": o.status, "image_size_px": list(c.image_size_wh), "error": o.error}
    if o.status != "ok":
        return d
    cam = o.camera
    d.update(cam.to_dict())
    d["error"] = None
    K, dist = cam.to_opencv()
    d["opencv_dist"] = dist.tolist()
    d.update(
        {
            "rms_px": o.rms_px,
            "max_px": o.max_px,
            "n_points": o.n_points,
            "std": o.std,
            "blender_matrix_world": blender_matrix_world_from_cv(cam.R_cam_world, cam.t_cam_world_m).tolist(),
        }
    )
    if o.correspondences is not None:
        d["grid_ordering"] = o.correspondences.ordering
        d["ordering_decided_by"] = o.correspondences.decided_by
    return d


def calibrate_survey(
    survey: Survey, options: PipelineOptions = PipelineOptions(), *, progress: progress_mod.ProgressFn | None = None
) -> PipelineRun:
    """Calibrate every camera of ``survey`` (jointly when it has placements and ``options.joint``)."""
    t0 = time.perf_counter()
    n = len(survey.cameras)
    outcomes = []
    for i, cam in enumerate(survey.cameras):
        progress_mod.call(progress, i, n, f"{cam.name}: finding grid and solving")
        outcomes.append(calibrate_camera(cam, survey, options))
    progress_mod.call(progress, n, n, "per-camera solves done")
    network, joint_error = None, None
    if survey.placements and options.joint:
        from .calib.joint import solve_joint

        outcomes, network, joint_error = solve_joint(survey, outcomes, options, progress=progress)
    result = build_result(outcomes, network, time.perf_counter() - t0)
    if network is not None:  # check tiles (placements[i].check_only): the independent figure
        from .calib.joint import check_tile_summary

        result["summary"].update(check_tile_summary(survey, result["placements"]))
    if joint_error:
        result["summary"]["joint_error"] = joint_error
    return PipelineRun(survey, tuple(outcomes), network, result, time.perf_counter() - t0)


def build_result(outcomes, network, time_s: float) -> dict:
    """The result JSON (CONTRACT.md domino-result/1)."""
    cams = [camera_result_dict(o) for o in outcomes]
    ok = [o for o in outcomes if o.status == "ok"]
    n_pts = sum(o.n_points for o in ok)
    rms = float(np.sqrt(sum(o.rms_px**2 * o.n_points for o in ok) / n_pts)) if n_pts else None
    result = {
        "format": RESULT_FORMAT,
        "cameras": cams,
        "placements": [],
        "summary": {
            "cameras_ok": len(ok),
            "cameras_failed": len(outcomes) - len(ok),
            "rms_px": rms,
            "time_s": round(time_s, 3),
            "solver": "joint" if network is not None else "per-camera",
        },
    }
    if network is not None:
        from .calib.joint import network_result_parts

        result["placements"], extra = network_result_parts(network)
        result["summary"].update(extra)
        # the accuracy on the floor the joint covariance promises (no truth needed): what a user of
        # the cameras gets where the dots were
        from .plan.prediction import pooled_rms

        per = []
        for o, d in zip(outcomes, cams):
            w = predicted_world_std_at_dots_mm(o)
            if w is not None:
                d["world_std_mm"] = w[0]
                per.append(w)
        if pooled_rms(per) is not None:
            result["summary"]["world_std_rms_mm"] = pooled_rms(per)
    return result


def predicted_world_std_at_dots_mm(o: CameraOutcome) -> tuple[float, int] | None:
    """(predicted RMS length of the floor error at the camera's measured dots, mm; number of dots)
    from its (10, 10) covariance; None without one (or when the dots are not on a floor plane)."""
    if o.status != "ok" or o.camera_cov is None or o.correspondences is None:
        return None
    if np.ptp(o.correspondences.points_world_m[:, 2]) > 1e-9:
        return None
    from .plan.prediction import floor_error_std_mm

    uv = np.asarray(o.correspondences.points_px, dtype=float)
    _, std = floor_error_std_mm(o.camera, o.camera_cov, 10, uv[np.all(np.isfinite(uv), axis=1)], per_axis=False)
    return (float(np.sqrt(np.mean(std**2))), len(std)) if len(std) else None
