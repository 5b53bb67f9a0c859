"""The calibration pipeline: survey -> dots -> labelling -> Tsai per photo -> joint solve.

Photos sharing a ``camera_id``, fixed cameras (``fixed_pose``) and hand-held boards (``board_pose``)
are always solved jointly (Pedersini's MVSC / MVMC), placements or not; ``PipelineOptions.joint``
False (``calibrate --per-camera``) solves every photo alone. A symmetric grid's labelling is chosen
across the survey (core.calib.labelling) before the photos are solved; a photo too weak alone
(near frontal) whose camera has other solved photos is started from their lens.

:func:`calibrate_survey` is what the ``calibrate`` command, the Blender operators and the demo
call. It never raises for one camera's failure: ANY exception inside one camera's photo reading,
detection, correspondences or Tsai solve gives that camera ``status = "failed"`` and an ``error``
sentence, and the rest are solved. It raises :class:`InputError` only for a survey that is
inconsistent as a whole (found by the joint solve).

No silently wrong camera (docs/promises.md). Each photo is first solved on its own, and:

- measured dots outside the image frame (by more than :data:`FRAME_MARGIN_PX`) are dropped and
  named; a camera most of whose dots are outside fails (wrong ``image_size_px``, or points of
  another image);
- a fitted principal point outside the image fails the camera; a weak view whose fitted principal
  point runs its solve off to a degenerate optimum (refused) is solved with it held, and warned;
- a survey ``focal_length_mm`` more than :data:`F_CHECK_STD` stds and :data:`F_CHECK_REL` from
  the photo's own estimate is named in a warning, and the joint solve starts from (and centres
  its lens prior on) the photo's value;
- the joint solve's result is checked against the photos solved alone (core.calib.joint): when
  it fails the check the per-camera results are kept and the summary says why;
- a camera solved farther from its ``position_hint_m`` than ``position_hint_tolerance_m``
  (default :data:`HINT_TOLERANCE_M`) plus 3 stds of its own centre is named in a warning.

Warnings go to each result camera's ``warnings`` and to ``summary.warnings``.

Size: over 800 lines on purpose: one photo's checks and the survey-wide steps (labelling, weak views
started from their camera's lens, the joint solve and its check) read the same per-photo outcomes;
splitting them would pass those internals between modules.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from . import progress as progress_mod
from .calib.correspondences import (
    Correspondences,
    GridCandidates,
    ambiguity_message,
    direct_correspondences,
    grid_candidates,
)
from .calib.tsai import SX_PRIOR_STD, TsaiOptions, TsaiResult, calibrate_coplanar, calibrate_points
from .calib.uncertainty import effective_sigma
from .errors import AmbiguityError, CalibrationError, DegenerateViewError, DominoError
from .geometry.camera_model import CAMERA_PARAM_NAMES, TsaiCamera
from .geometry.conventions import blender_matrix_world_from_cv
from .io.survey import RESULT_FORMAT, Survey, SurveyPhoto

if TYPE_CHECKING:
    from collections.abc import Sequence

    from .calib.network_solver import NetworkResult
    from .detect.detection import GridDetection

#: A measured dot this far (px) outside the image frame [-0.5, W - 0.5] x [-0.5, H - 0.5] is dropped.
FRAME_MARGIN_PX = 2.0
#: A camera with fewer dots than this inside the frame fails.
MIN_DOTS = 6
#: The survey's focal length is contradicted by a photo when it is more than F_CHECK_STD of the
#: photo's own std AND F_CHECK_REL (relative) from the photo's own Tsai estimate.
F_CHECK_STD = 3.0
F_CHECK_REL = 0.2
#: Distance (m) from ``position_hint_m`` beyond which a solved camera is flagged, when the survey
#: camera gives no ``position_hint_tolerance_m``.
HINT_TOLERANCE_M = 1.0


@dataclass(frozen=True)
class PipelineOptions:
    """Options of :func:`calibrate_survey`.

    Attributes:
        polarity: grid finder dot polarity override (None: the survey's, else auto).
        sigma_px: dot localisation std (px) for the covariance; None: the survey's, else estimated.
        joint: solve cameras and placements jointly when the survey has placements.
        focal_prior_rel_std: relative std of the weak lens prior from ``focal_length_mm`` (None: no prior).
        tsai_multistart: each camera's own Tsai solve runs from several starts and keeps the best
            (:class:`core.calib.tsai.TsaiOptions` ``multistart``). :func:`calibrate_survey` with a
            joint solve first solves the cameras with given points from one start (the joint
            solve's starting values) and repeats them with every start when the joint answer is
            not used (the per-camera answers are then the result).
        dot_weights: each dot weighs by its own std (the grid finder's ``sigma_px``, the survey's
            ``points_sigma_px``: a doubtful dot above the photo's noise is down-weighted and
            judged by the outlier test against its own std, docs/file_format.md). False: every
            dot of a photo alike (before; the benchmark's baseline, bench/dot_weights.py).
        max_missing: a photo's grid found with up to this many dots missing (cut by the border or
            hidden: :class:`core.detect.detection.GridFinderOptions` ``max_missing``) is solved from
            the others, and its camera's warnings name the missing dots; 0 refuses such a photo.
    """

    polarity: str | None = None
    sigma_px: float | None = None
    joint: bool = True
    focal_prior_rel_std: float | None = None
    tsai_multistart: bool = True
    dot_weights: bool = True
    max_missing: int = 2


@dataclass(frozen=True, eq=False)
class PhotoOutcome:
    """Everything known about one photo of the survey after the pipeline (``survey_photo``; its
    ``camera`` is the camera solved from it)."""

    name: str
    survey_photo: SurveyPhoto
    status: str  # "ok" | "failed"
    error: str | None = None
    points_px: np.ndarray | None = None  # (rows*cols, 2) finder / given order, NaN = not seen
    #: (rows*cols,) each dot's own std per axis, px, in the order of ``points_px`` (the finder's
    #: ``sigma_px`` or the survey's ``points_sigma_px``); None: all at the photo's noise
    points_sigma_px: np.ndarray | None = None
    detection: GridDetection | None = None  # when the finder ran
    correspondences: Correspondences | None = None
    tsai: TsaiResult | None = None  # per-camera solve
    camera: TsaiCamera | None = None  # final camera (joint when solved jointly)
    std: dict = field(default_factory=dict)
    #: the camera's covariance in CAMERA_PARAM_NAMES order: a photo alone's (10, 10) or (11, 11) (see
    #: tsai_camera_cov), the joint solve's (12, 12) with sx last (NetworkCovariance.camera_cov)
    camera_cov: np.ndarray | None = None
    rms_px: float | None = None
    #: RMS with each dot's residual divided by its own scale (a doubtful dot's at its std), px;
    #: None when no dot has a std of its own (then ``rms_px``)
    rms_weighted_px: float | None = None
    max_px: float | None = None
    n_points: int = 0
    warnings: tuple[str, ...] = ()  # questionable inputs, named (result camera ``warnings``)
    dropped_dots: tuple[dict, ...] = ()  # measured dots dropped before the solve (outside the frame)
    focal_start_mm: float | None = None  # the lens value the joint solve starts from, when not the survey's


@dataclass(frozen=True, eq=False)
class PipelineRun:
    """The outcome of :func:`calibrate_survey`: per-photo outcomes (in the survey's photo order), the joint
    solve, the result JSON."""

    survey: Survey
    photos: tuple[PhotoOutcome, ...]
    network: NetworkResult | None
    result: dict
    time_s: float
    #: wall time of each stage, s: ``per_camera`` (grids and Tsai), ``joint`` (the joint solve) with
    #: ``joint_phases`` (:attr:`core.calib.network.data.NetworkResult.timing_s`), ``result``.
    timing_s: dict = field(default_factory=dict)

    @property
    def cameras(self) -> tuple[PhotoOutcome, ...]:
        """Deprecated alias of :attr:`photos` (the same tuple; read-only), kept for old scripts."""
        return self.photos


#: Deprecated alias of :class:`PhotoOutcome` (one photo's outcome, not one camera's), kept for old scripts.
CameraOutcome = PhotoOutcome


def _points_for(photo: SurveyPhoto, opts: PipelineOptions, survey: Survey):
    """(points_px in the survey's or the finder's order, detection or None, given_order: bool)."""
    if photo.points_px is not None:
        return photo.points_px, None, True
    from .detect.grid_finder import GridFinderOptions, find_grid, with_missing_hint
    from .io.images import load_image

    assert photo.image_path is not None and photo.grid is not None  # a photo without points_px has both (read_survey)
    image = load_image(photo.image_path, expected_size_wh=photo.image_size_wh)
    polarity = opts.polarity or photo.dot_polarity or survey.target.dot_polarity or "auto"
    options = GridFinderOptions(polarity=polarity, target=survey.target, max_missing=opts.max_missing)
    det = find_grid(image, photo.grid.rows, photo.grid.cols, options=options)
    det = with_missing_hint(image, det, options, "--max-missing {n} (the Calibrate panel's Missing Dots)")
    return (det.points_px if det.found else None), det, False


def dot_sigmas(photo: SurveyPhoto, det: GridDetection | None, n_points: int) -> np.ndarray | None:
    """(n_points,) each dot's own localisation std, px, in the order of the photo's points: the
    survey's ``points_sigma_px`` for given dots, the grid finder's ``sigma_px`` for found ones
    (docs/file_format.md); None when neither states one."""
    if det is None:
        s = photo.points_sigma_px
    else:
        s = det.sigma_px if len(det.sigma_px) == n_points else None
    return None if s is None else np.asarray(s, dtype=float).reshape(n_points)


def inside_frame(
    points_px: np.ndarray, image_size_wh: tuple[int, int], margin_px: float = FRAME_MARGIN_PX
) -> np.ndarray:
    """(N,) True where a point lies inside the image frame (pixel centres 0..W-1, 0..H-1, each
    pixel half a pixel wide) widened by ``margin_px``; NaN rows are False."""
    w, h = image_size_wh
    uv = np.asarray(points_px, dtype=float).reshape(-1, 2)
    with np.errstate(invalid="ignore"):
        return (
            (uv[:, 0] >= -0.5 - margin_px)
            & (uv[:, 0] <= w - 0.5 + margin_px)
            & (uv[:, 1] >= -0.5 - margin_px)
            & (uv[:, 1] <= h - 0.5 + margin_px)
        )


def _drop_outside_frame(photo: SurveyPhoto, pts: np.ndarray) -> tuple[np.ndarray, list[dict]]:
    """Measured points with those outside the frame set to NaN, and the dropped ones named.

    Raises:
        CalibrationError: fewer than MIN_DOTS measured dots remain in the frame."""
    pts = np.array(pts, dtype=float)
    seen = np.all(np.isfinite(pts), axis=1)
    inside = inside_frame(pts, photo.image_size_wh)
    out_idx = np.flatnonzero(seen & ~inside)
    rc = photo.grid.indices_rc() if photo.grid is not None else None
    dropped = [
        {
            "index": int(i),
            "rc": rc[i].tolist() if rc is not None else None,
            "uv_px": pts[i].tolist(),
            "reason": "outside the image frame",
        }
        for i in out_idx
    ]
    w, h = photo.image_size_wh
    n_in = int(np.sum(seen & inside))
    if n_in < MIN_DOTS and (out_idx.size or n_in == 0):  # (too few measured at all: Tsai says so)
        if out_idx.size:
            e = dropped[0]
            where = f"dot ({e['rc'][0]}, {e['rc'][1]})" if e["rc"] is not None else f"point {e['index']}"
            raise CalibrationError(
                f"{out_idx.size} of {int(seen.sum())} measured dots lie outside the {w}x{h} image (e.g. {where} at "
                f"({e['uv_px'][0]:.6g}, {e['uv_px'][1]:.6g}) px): image_size_px is wrong, or the points are in another "
                "image's pixel coordinates"
            )
        raise CalibrationError(
            f"only {n_in} of {len(pts)} dots are measured (the others are null): a camera needs at least "
            f"{MIN_DOTS}; measure more dots or give the photo"
        )
    pts[out_idx] = np.nan
    return pts, dropped


def _dropped_warning(photo: SurveyPhoto, dropped: list[dict]) -> str:
    w, h = photo.image_size_wh
    names = ", ".join(
        (f"dot ({d['rc'][0]}, {d['rc'][1]})" if d["rc"] is not None else f"point {d['index']}")
        + f" at ({d['uv_px'][0]:.6g}, {d['uv_px'][1]:.6g}) px"
        for d in dropped[:4]
    )
    more = f" and {len(dropped) - 4} more" if len(dropped) > 4 else ""
    return f"{len(dropped)} measured dot(s) outside the {w}x{h} image dropped: {names}{more}"


def principal_point_inside(camera: TsaiCamera) -> bool:
    """True when the camera's principal point lies inside its image (a fitted one outside is not
    a lens: OpenCV refuses it too)."""
    (cx, cy), (w, h) = camera.principal_point_px, camera.image_size_wh
    return bool(-0.5 <= cx <= w - 0.5 and -0.5 <= cy <= h - 0.5)


def _tsai_options(
    photo: SurveyPhoto,
    opts: PipelineOptions,
    sigma_px: float | None,
    *,
    require_above_plane: bool,
    in_group: bool = False,
    group_lens: tuple[float, float] | None = None,
) -> TsaiOptions:
    """Tsai's options for one photo. ``in_group``: the photo is one of several of its ``camera_id``
    and the joint solve follows: its own solve holds the principal point at the nominal one (a
    single view barely sees it; the joint solve fits it from all the photos) and leaves kappa2 to
    the joint solve."""
    prior = None
    f_guess, k1_guess = photo.focal_length_mm, photo.kappa1_per_mm2 or 0.0
    if opts.focal_prior_rel_std and photo.focal_length_mm:
        prior = opts.focal_prior_rel_std * photo.focal_length_mm
    if group_lens is not None:  # a view too weak alone: the lens of its camera's other photos starts it
        f_guess, k1_guess = group_lens
        prior = GROUP_F_PRIOR_REL * f_guess
    return TsaiOptions(
        focal_length_mm=f_guess,
        focal_prior_std_mm=prior,
        principal_point_px=photo.principal_point_px,
        fit_principal_point=photo.fit_principal_point and not in_group,
        kappa1_guess_per_mm2=k1_guess,
        fit_kappa2=photo.lens_model == "kappa1_kappa2" and not in_group,
        sigma_px=sigma_px,
        require_above_plane=require_above_plane,
        # its f comes from the joint solve of every photo of its camera, not from this view
        max_rel_std_f=np.inf if group_lens is not None else TsaiOptions.max_rel_std_f,
        multistart=opts.tsai_multistart,
    )


@dataclass(frozen=True, eq=False)
class _Prepared:
    """One photo after its dots are known: the given correspondences, or its candidate labellings."""

    points_px: np.ndarray
    detection: GridDetection | None
    correspondences: Correspondences | None = None
    points_sigma_px: np.ndarray | None = None  # (len(points_px),) per-dot std, px, or None
    candidates: GridCandidates | None = None
    warnings: tuple[str, ...] = ()
    dropped: tuple[dict, ...] = ()


def _guarded(photo: SurveyPhoto, fn, *args):
    """``fn(*args)``, with any exception turned into this camera's failed outcome (module docstring)."""
    try:
        return fn(*args)
    except DominoError as exc:
        return PhotoOutcome(photo.name, photo, "failed", error=str(exc))
    except Exception as exc:  # noqa: BLE001 - one camera never loses the run (cv2.error, LinAlgError, ...)
        return PhotoOutcome(
            photo.name, photo, "failed", error=f"could not be solved ({type(exc).__name__}: {exc}); please report it"
        )


def calibrate_photo(photo: SurveyPhoto, survey: Survey, opts: PipelineOptions = PipelineOptions()) -> PhotoOutcome:
    """Find the grid (or take the given points), resolve correspondences and solve Tsai for one photo
    on its own (its hints decide its labelling).

    Never raises for this photo's problem (module docstring): any exception becomes a failed
    outcome with the reason (an unexpected one says so, with its type)."""
    prep = _guarded(photo, _prepare, photo, survey, opts)
    if isinstance(prep, PhotoOutcome):
        return prep
    return _guarded(photo, _solve_prepared, photo, survey, opts, prep, None)


#: Deprecated alias of :func:`calibrate_photo`, kept for old scripts.
calibrate_camera = calibrate_photo


def _prepare(
    photo: SurveyPhoto, survey: Survey, opts: PipelineOptions, focal_length_mm: float | None = None
) -> _Prepared | PhotoOutcome:
    pts, det, given_order = _points_for(photo, opts, survey)
    if pts is None:
        return PhotoOutcome(photo.name, photo, "failed", error=f"grid not found: {det.reason}", detection=det)
    dropped: list[dict] = []
    warns: list[str] = []
    sig = dot_sigmas(photo, det, len(pts)) if opts.dot_weights else None
    if det is not None and det.missing.any():
        n_all = len(det.missing)
        warns.append(f"{det.diagnostics.missing_note}: solved from {n_all - int(det.missing.sum())} of {n_all}")
    if given_order:
        pts, dropped = _drop_outside_frame(photo, pts)
        if dropped:
            warns.append(_dropped_warning(photo, dropped))
    if photo.points_world_m is not None:
        corr = direct_correspondences(photo.points_world_m, pts)
    elif given_order:
        assert photo.grid is not None  # no points_world_m: the photo has a grid (read_survey)
        corr = direct_correspondences(photo.grid.points_world_m(), pts)
        rc = photo.grid.indices_rc()[corr.finder_idx]
        corr = Correspondences(corr.points_world_m, corr.points_px, rc, corr.finder_idx, "given", "given", {}, None)
    else:
        assert photo.grid is not None  # no points_world_m: the photo has a grid (read_survey)
        cands = grid_candidates(
            photo.grid,
            pts,
            image_size_wh=photo.image_size_wh,
            pixel_size_mm=photo.pixel_size_mm,
            focal_length_mm=focal_length_mm or photo.focal_length_mm,
            principal_point_px=photo.principal_point_px,
        )
        return _Prepared(pts, det, candidates=cands, warnings=tuple(warns), dropped=tuple(dropped), points_sigma_px=sig)
    return _Prepared(pts, det, correspondences=corr, warnings=tuple(warns), dropped=tuple(dropped), points_sigma_px=sig)


def _solve_prepared(
    photo: SurveyPhoto,
    survey: Survey,
    opts: PipelineOptions,
    prep: _Prepared,
    decision,
    in_group: bool = False,
    group_lens: tuple[float, float] | None = None,
) -> PhotoOutcome:
    """Tsai's solve of one prepared photo. ``decision``: its labelling (core.calib.labelling), or
    None: the photo's own hints decide."""
    sigma = opts.sigma_px if opts.sigma_px is not None else survey.sigma_px
    corr = prep.correspondences
    if corr is None:
        cands = prep.candidates
        assert cands is not None  # _Prepared holds correspondences or candidates
        if decision is None:
            from .calib.correspondences import choose_by_hints

            k, how = choose_by_hints(
                cands,
                position_hint_m=photo.position_hint_m if photo.board_pose is None else None,
                leftmost_dot_rc=photo.leftmost_dot_rc,
                grid=photo.grid,
            )
            if k is None:
                raise AmbiguityError(ambiguity_message(cands))
        else:
            if decision.index is None:
                raise AmbiguityError(decision.error)
            k, how = decision.index, decision.decided_by
        corr = cands.correspondences(k, how)  # type: ignore[arg-type]  # how is set whenever k is
    given_order = prep.candidates is None and photo.points_world_m is None
    # given (r, c) order: a mirrored grid spec must be reported, not solved below the floor
    topts = _tsai_options(
        photo,
        opts,
        sigma,
        require_above_plane=given_order and photo.grid is not None,
        in_group=in_group,
        group_lens=group_lens,
    )
    warns = list(prep.warnings)
    z = corr.points_world_m[:, 2]
    solve = calibrate_coplanar if np.ptp(z) < 1e-9 else calibrate_points
    corr_sigma = None if prep.points_sigma_px is None else prep.points_sigma_px[corr.finder_idx]

    def solve_with(fit_pp: bool):
        return solve(
            corr.points_world_m,
            corr.points_px,
            image_size_wh=photo.image_size_wh,
            pixel_size_mm=photo.pixel_size_mm,
            options=topts
            if fit_pp == topts.fit_principal_point
            else dataclasses.replace(topts, fit_principal_point=fit_pp),
            points_sigma_px=corr_sigma,
        )

    def outside(res) -> str:
        (cx, cy), (w, h) = res.camera.principal_point_px, photo.image_size_wh
        return f"the fitted principal point ({cx:.0f}, {cy:.0f}) px lies outside the {w}x{h} image"

    try:
        res = solve_with(topts.fit_principal_point)
        why_held = None if principal_point_inside(res.camera) or not topts.fit_principal_point else outside(res)
    except (DegenerateViewError, CalibrationError) as exc:
        if not topts.fit_principal_point:
            raise
        why_held = str(exc)
    if why_held is not None:
        # one view of a plane barely sees the principal point: freed, a weak view can run off to a
        # degenerate optimum (f -> 0) that the frontal test then refuses, or out of the image
        # (a few doubtful dots weighed down, bench/dot_weights.py); held, it may solve
        res = solve_with(False)
        warns.append(
            f"its view alone does not determine the principal point (with it fitted: {why_held}); solved with it "
            "held at the nominal one (photograph a larger or nearer grid, or set fit_principal_point false)"
        )
    if not principal_point_inside(res.camera):
        raise CalibrationError(
            f"{outside(res)}: the dots are not in this image's pixel coordinates (check image_size_px), or this "
            "view cannot determine it (set fit_principal_point false)"
        )
    focal_start = None
    f_warn = focal_check(photo, res)
    if f_warn is not None:
        warns.append(f_warn)
        focal_start = float(res.camera.f_mm)
    return PhotoOutcome(
        photo.name,
        photo,
        "ok",
        points_px=prep.points_px,
        points_sigma_px=prep.points_sigma_px,
        detection=prep.detection,
        correspondences=corr,
        tsai=res,
        camera=res.camera,
        std=res.std_dict(),
        camera_cov=tsai_camera_cov(res),
        rms_px=res.rms_px,
        rms_weighted_px=res.rms_weighted_px,
        max_px=res.max_px,
        n_points=res.n_points,
        warnings=tuple(warns),
        dropped_dots=prep.dropped,
        focal_start_mm=focal_start,
    )


def _label_items(survey: Survey, preps: list) -> tuple[list[int], list]:
    """The photos that need a labelling, as core.calib.labelling items (their survey indices too)."""
    from .calib.labelling import LabelItem

    count: dict[str, int] = {}
    for c in survey.photos:
        if c.camera_id is not None:
            count[c.camera_id] = count.get(c.camera_id, 0) + 1
    idx, items = [], []
    for i, (photo, prep) in enumerate(zip(survey.photos, preps)):
        if not isinstance(prep, _Prepared) or prep.candidates is None:
            continue
        idx.append(i)
        items.append(
            LabelItem(
                name=photo.name,
                candidates=prep.candidates,
                pose_key=photo.camera_id if photo.fixed_pose else photo.name,  # type: ignore[arg-type]  # fixed_pose needs a camera_id (read_survey)
                # a hand-held camera's own pose makes the labelling irrelevant only where the grid's dots
                # are fixed (no placements: a sheet): a grid over placements ties each dot to its tile
                free_pose=(not photo.fixed_pose) and count.get(photo.camera_id or "", 0) > 1 and not survey.placements,
                board=photo.board_pose,
                grid_key=repr(photo.grid.to_dict()),  # type: ignore[union-attr]  # candidates come from a grid
                position_hint_m=photo.position_hint_m,
                leftmost_dot_rc=photo.leftmost_dot_rc,
                grid=photo.grid,
            )
        )
    return idx, items


#: Relative std of the focal prior that starts a view too weak alone (near frontal) from the lens
#: of its camera's other photos (the joint solve has no such prior: it fits f from all of them).
GROUP_F_PRIOR_REL = 0.1


def _rescue_weak_views(survey, options, preps, outcomes, decisions, count, solve) -> list:
    """Photos of a ``camera_id`` that failed alone although others of the id were solved (a near
    frontal view: f and Tz inseparable in one photo, Pedersini's case for MVSC) are solved again
    from the lens of those others (median f and kappa1, a 10 % prior on f for this initial
    solve only); the labelling is then decided again with them (photos whose labelling changes
    are solved again too)."""
    from .calib.labelling import decide_labelling

    lens: dict[str, tuple[float, float]] = {}
    for cid in {c.physical_camera_id for c in survey.photos}:
        ok = [o for o, c in zip(outcomes, survey.photos) if c.physical_camera_id == cid and o.status == "ok"]
        if ok:
            lens[cid] = (
                float(np.median([o.camera.f_mm for o in ok])),
                float(np.median([o.camera.kappa1_per_mm2 for o in ok])),
            )
    retry = [
        i
        for i, (c, o) in enumerate(zip(survey.photos, outcomes))
        if o.status != "ok"
        and count[c.physical_camera_id] > 1
        and c.physical_camera_id in lens
        and not (isinstance(preps[i], PhotoOutcome) and (o.error or "").startswith("grid not found"))
    ]
    if not retry:
        return outcomes
    outcomes = list(outcomes)
    for i in retry:
        c = survey.photos[i]
        if isinstance(preps[i], PhotoOutcome):
            preps[i] = _guarded(c, _prepare, c, survey, options, lens[c.physical_camera_id][0])
    idx, items = _label_items(survey, preps)
    new = dict(zip(idx, decide_labelling(items))) if items else {}
    for i, c in enumerate(survey.photos):
        if isinstance(preps[i], PhotoOutcome):
            outcomes[i] = preps[i]
            continue
        changed = i in new and (i not in decisions or new[i].index != decisions[i].index)
        if i in retry:
            outcomes[i] = solve(i, new.get(i), lens[c.physical_camera_id])
        elif changed:
            outcomes[i] = solve(i, new.get(i))
    decisions.update(new)
    return outcomes


def is_multiview(survey: Survey) -> bool:
    """The survey uses Pedersini's multi-view modes: several photos of one ``camera_id``, a fixed
    camera or a hand-held board (its photos are then always solved together, placements or not)."""
    ids = [c.camera_id for c in survey.photos if c.camera_id is not None]
    return len(ids) != len(set(ids)) or any(c.fixed_pose or c.board_pose is not None for c in survey.photos)


def focal_check(photo: SurveyPhoto, res: TsaiResult) -> str | None:
    """The warning when the survey's ``focal_length_mm`` contradicts the photo's own estimate, else None."""
    if photo.focal_length_mm is None:
        return None
    f_photo = float(res.camera.f_mm)
    std = res.std_of("f_mm") if "f_mm" in res.param_names else float("nan")
    diff = abs(photo.focal_length_mm - f_photo)
    if not (diff > F_CHECK_REL * f_photo and (not np.isfinite(std) or diff > F_CHECK_STD * std)):
        return None
    ratio = photo.focal_length_mm / f_photo
    why = ""
    if 3.0 < ratio < 16.0:  # crop factors of small sensors (1/2.3" ~5.6, 1/4" ~11)
        why = ": a 35 mm-equivalent value?"
    elif 1 / 1.2 > ratio or ratio > 1.2:
        why = ": another lens, or a zoom setting?"
    return (
        f"the photo says f = {f_photo:.3g} mm (std {std:.2g}), the survey says focal_length_mm = "
        f"{photo.focal_length_mm:.3g}{why} The joint solve starts from the photo's value; fix focal_length_mm"
    )


#: The camera kernel's parameter order, the layout of every (10, 10) camera covariance.
CAMERA_COV_NAMES = CAMERA_PARAM_NAMES


def tsai_camera_cov(res: TsaiResult) -> np.ndarray:
    """A single-view solve's covariance as (12, 12): CAMERA_COV_NAMES order, then the held sx (zeros
    where held fixed), as the joint solve's camera covariance. The held sx = 1 +- ``sx_prior_std``
    is in it with its cross terms (``-sx_sensitivity sx_prior_std^2``): the consider term moves the
    pose and f along with sx, which leaves the floor points at the dots where they were (what
    :func:`core.plan.prediction.floor_point_jacobian` with sx's column shows)."""
    idx = [CAMERA_COV_NAMES.index(n) for n in res.param_names]
    n = len(CAMERA_COV_NAMES)
    C = np.zeros((n + 1, n + 1))
    C[np.ix_(idx, idx)] = res.covariance
    if res.sx_sensitivity is not None and res.sx_prior_std > 0:
        var = res.sx_prior_std**2
        C[idx, n] = C[n, idx] = -np.asarray(res.sx_sensitivity) * var
        C[n, n] = var
    return C


def camera_result_dict(o: PhotoOutcome) -> dict:
    """One ``cameras[i]`` entry of the result JSON (docs/file_format.md)."""
    c = o.survey_photo
    d: dict = {"name": o.name, "status": o.status, "image_size_px": list(c.image_size_wh), "error": o.error}
    if o.status != "ok":
        if o.warnings:
            d["warnings"] = list(o.warnings)
        return d
    cam = o.camera
    assert cam is not None  # status ok
    d.update(cam.to_dict())
    d["error"] = None
    K, dist = cam.to_opencv()
    d["opencv_dist"] = dist.tolist()
    d.update(
        {
            "rms_px": o.rms_px,
            **({"rms_weighted_px": o.rms_weighted_px} if o.rms_weighted_px is not None else {}),
            "max_px": o.max_px,
            "n_points": o.n_points,
            "std": o.std,
            "blender_matrix_world": blender_matrix_world_from_cv(cam.R_cam_world, cam.t_cam_world_m).tolist(),
        }
    )
    if c.board_pose is not None:
        d["board_pose"] = c.board_pose
    if o.correspondences is not None:
        d["grid_ordering"] = o.correspondences.ordering
        d["ordering_decided_by"] = o.correspondences.decided_by
    if o.dropped_dots:
        d["dropped_dots"] = [dict(x) for x in o.dropped_dots]
    if o.warnings:
        d["warnings"] = list(o.warnings)
    return d


def calibrate_survey(
    survey: Survey, options: PipelineOptions = PipelineOptions(), *, progress: progress_mod.ProgressFn | None = None
) -> PipelineRun:
    """Calibrate every camera of ``survey``: each photo alone, then jointly when the survey has
    placements or uses the multi-view modes (:func:`is_multiview`) and ``options.joint``.

    Photos whose grid labelling the photo alone cannot decide are labelled across the survey
    first (core.calib.labelling: free poses, free boards, consistency across shared poses)."""
    from .calib.labelling import decide_labelling

    t0 = time.perf_counter()
    n = len(survey.photos)
    joint = options.joint and (bool(survey.placements) or is_multiview(survey))
    preps = []
    for i, photo in enumerate(survey.photos):
        progress_mod.call(progress, i, 2 * n, f"{photo.name}: finding grid")
        preps.append(_guarded(photo, _prepare, photo, survey, options))
    count: dict[str, int] = {}
    for c in survey.photos:
        count[c.physical_camera_id] = count.get(c.physical_camera_id, 0) + 1

    def solve(i, decision, group_lens=None, opts=options):
        photo = survey.photos[i]
        in_group = joint and count[photo.physical_camera_id] > 1
        return _guarded(photo, _solve_prepared, photo, survey, opts, preps[i], decision, in_group, group_lens)

    # with a joint solve, one Tsai start per camera with given points (the joint solve's start);
    # a camera that fails so, or every one when the joint answer is not used, is solved again
    # from every start (the finder's cameras always are: their grid finding dominates)
    one_start = dataclasses.replace(options, tsai_multistart=False) if joint and options.tsai_multistart else None
    idx, items = _label_items(survey, preps)
    decisions = dict(zip(idx, decide_labelling(items))) if items else {}
    outcomes, quick = [], {}
    for i, (photo, prep) in enumerate(zip(survey.photos, preps)):
        progress_mod.call(progress, n + i, 2 * n, f"{photo.name}: solving")
        if isinstance(prep, PhotoOutcome):
            outcomes.append(prep)
            continue
        o = solve(i, decisions.get(i), opts=one_start) if one_start and photo.points_px is not None else None
        if o is not None and o.status == "ok":
            quick[i] = o
        else:
            o = solve(i, decisions.get(i))
        outcomes.append(o)
    if joint:
        outcomes = _rescue_weak_views(survey, options, preps, outcomes, decisions, count, solve)
    progress_mod.call(progress, 2 * n, 2 * n, "per-photo solves done")
    timing: dict = {"per_camera": time.perf_counter() - t0}
    network, joint_error = None, None
    if joint:
        from .calib.joint import solve_joint

        t1 = time.perf_counter()
        per_camera = list(outcomes)
        outcomes, network, joint_error = solve_joint(survey, outcomes, options, progress=progress)
        timing["joint"] = time.perf_counter() - t1
        if network is not None:
            timing["joint_phases"] = dict(network.timing_s)
        elif quick:  # the per-camera answers are the result: each from every start
            t1 = time.perf_counter()
            outcomes = list(per_camera)
            for i, o in quick.items():
                if outcomes[i] is o:  # (not a weak view the rescue solved again)
                    outcomes[i] = solve(i, decisions.get(i))
            timing["per_camera_again"] = time.perf_counter() - t1
    t1 = time.perf_counter()
    outcomes = [hint_check(o) for o in outcomes]
    if network is None:  # no joint solve: a fit_sx asked for is held, say so
        outcomes = [_sx_held_note(o) for o in outcomes]
    outcomes = lens_check(outcomes, network, options.sigma_px if options.sigma_px is not None else survey.sigma_px)
    result = build_result(outcomes, network, time.perf_counter() - t0)
    if network is not None and survey.placements:  # check tiles (placements[i].check_only): the independent figure
        from .calib.joint import check_tile_summary

        result["summary"].update(check_tile_summary(survey, result["placements"]))
    if joint_error:
        result["summary"]["joint_error"] = joint_error
    timing["result"] = time.perf_counter() - t1
    return PipelineRun(survey, tuple(outcomes), network, result, time.perf_counter() - t0, timing)


def lens_check(outcomes: list[PhotoOutcome], network: NetworkResult | None, sigma_px: float | None) -> list:
    """``outcomes`` with a warning on every photo whose residuals (or its camera's, pooled) show a
    systematic radial, aspect-ratio or decentering pattern its lens model cannot follow
    (core.calib.lens_check). Each dot's residual is divided by its dot scale (a doubtful dot's at
    its own std, core.calib.uncertainty.relative_dot_scale): one partly hidden dot is no pattern."""
    from .calib.joint import fitted_sx, grid_order_points, grid_order_sigmas
    from .calib.lens_check import lens_warnings
    from .calib.uncertainty import relative_dot_scale

    def at_own_std(res: np.ndarray, sigmas: np.ndarray | None) -> np.ndarray:
        scale = relative_dot_scale(sigmas)
        return res if scale is None else res / scale[:, None]

    photos, sigma_dof = [], None
    by_name = {o.name: o for o in outcomes}
    if network is not None:
        sigma = float(network.sigma_px)
        sx_fitted = fitted_sx(outcomes)
        for j, name in enumerate(network.photo_names):
            o = by_name.get(name)
            if o is None or o.status != "ok" or network.photo_status[j] != "ok":
                continue
            res = np.asarray(network.residuals_px[j], float)
            if o.survey_photo.grid is not None:
                pts, sig = grid_order_points(o), grid_order_sigmas(o)
            else:
                c = o.correspondences
                assert c is not None  # status ok
                pts = c.points_px
                sig = None if o.points_sigma_px is None else o.points_sigma_px[c.finder_idx]
            if len(pts) != len(res):
                continue
            res = at_own_std(res, sig)
            used = np.asarray(network.used[j], bool)
            photos.append(
                _lens_photo(o, network.cameras[j], pts[used], res[used], sx_fitted[o.survey_photo.physical_camera_id])
            )
    else:
        dof = 0
        for o in outcomes:
            if o.status != "ok" or o.correspondences is None:
                continue
            c = o.correspondences
            res = c.points_px - o.camera.project(c.points_world_m)  # type: ignore[union-attr]  # status ok
            res = at_own_std(res, None if o.points_sigma_px is None else o.points_sigma_px[c.finder_idx])
            photos.append(_lens_photo(o, o.camera, c.points_px, res))
            dof += 2 * len(res) - (len(o.tsai.param_names) if o.tsai is not None else 0)
        sigma = sigma_px
    if not photos:
        return list(outcomes)
    if sigma is None:  # per photo: the pooled sigma of the photos solved alone (SSR over its dof)
        ssr = sum(float(np.nansum(p["residuals_px"] ** 2)) for p in photos)
        n_res = sum(int(np.isfinite(p["residuals_px"]).sum()) for p in photos)
        if dof > 0:  # the one estimator (its n_data - parameters: what dof counted)
            sigma, sigma_dof = effective_sigma(ssr, n_res, n_res - dof, what="the photos solved alone")
        else:
            sigma, sigma_dof = None, None
    # sigma None: no residual degrees of freedom, no dot std to test the patterns against
    notes = lens_warnings(photos, sigma, sigma_dof) if sigma is not None else {}
    return [dataclasses.replace(o, warnings=(*o.warnings, notes[o.name])) if o.name in notes else o for o in outcomes]


def _lens_photo(o: PhotoOutcome, camera, pts, res, sx_fitted: bool = False) -> dict:
    c = o.survey_photo
    return {
        "name": o.name,
        "camera_id": c.physical_camera_id,
        "lens_model": c.lens_model,
        "sx_fitted": sx_fitted,
        "fit_principal_point": c.fit_principal_point,
        "camera": camera,
        "points_px": np.asarray(pts, float),
        "residuals_px": np.asarray(res, float),
    }


def _sx_held_note(o: PhotoOutcome) -> PhotoOutcome:
    """``o`` with a warning when the survey asks to fit its sx (``fit_sx: true``) but it was solved
    alone (``--per-camera``, or the joint answer was not used): one view holds sx = 1."""
    if o.status != "ok" or o.survey_photo.fit_sx is not True:
        return o
    note = (
        "fit_sx is true but this photo was solved alone (no joint solve), and one view of a plane cannot "
        f"tell the pixel aspect from a tilt: sx = 1 is held (its std carry sx = 1 +- {SX_PRIOR_STD:g})"
    )
    return dataclasses.replace(o, warnings=o.warnings + (note,))


def hint_check(o: PhotoOutcome) -> PhotoOutcome:
    """``o`` with a warning when its camera is farther from ``position_hint_m`` than the hint's
    tolerance (measured points keep their labelling; for photos the hint chose it)."""
    c = o.survey_photo
    if o.status != "ok" or c.position_hint_m is None or o.camera is None:
        return o
    tol = c.position_hint_tolerance_m if c.position_hint_tolerance_m is not None else HINT_TOLERANCE_M
    d = float(np.linalg.norm(np.asarray(o.camera.position_m) - np.asarray(c.position_hint_m)))
    std = np.asarray((o.std or {}).get("position_m") or [0.0], dtype=float)
    slack = 3.0 * float(np.linalg.norm(std)) if np.all(np.isfinite(std)) else 0.0  # a weak single view
    if d <= tol + slack:
        return o
    why = (
        " Are points_px in the grid's (r, c) order (not rotated 180 degrees)? Is the grid or the hint wrong?"
        if c.points_px is not None
        else " Is the grid (origin_m, steps) or the hint wrong, or the photo of another camera?"
    )
    msg = (
        f"solved {d:.2f} m from its position_hint_m (tolerance {tol:g} m; the camera is at "
        f"[{', '.join(f'{v:.2f}' for v in o.camera.position_m)}] m).{why}"
    )
    return dataclasses.replace(o, warnings=(*o.warnings, msg))


def build_result(outcomes: Sequence[PhotoOutcome], network: NetworkResult | None, time_s: float) -> dict:
    """The result JSON (docs/file_format.md domino-result/1)."""
    cams = [camera_result_dict(o) for o in outcomes]
    ok = [o for o in outcomes if o.status == "ok"]
    n_pts = sum(o.n_points for o in ok)
    rms = float(np.sqrt(sum((o.rms_px or 0.0) ** 2 * o.n_points for o in ok) / n_pts)) if n_pts else None
    result: dict[str, Any] = {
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
        if network.board_poses:
            from .calib.joint import board_poses_result

            result["board_poses"] = board_poses_result(network)
        # the accuracy on the floor the joint covariance promises (no truth needed): what a user of
        # the cameras gets where the dots were
        from .plan.prediction import pooled_rms

        per = []
        for o, d in zip(outcomes, cams):
            w = camera_joint_dot_std_mm(o)
            if w is not None:
                d["world_std_mm"] = w[0]
                per.append(w)
        if pooled_rms(per) is not None:
            result["summary"]["world_std_rms_mm"] = pooled_rms(per)
    result["summary"]["warnings"] = list(result["summary"].get("warnings", [])) + [
        f"{o.name}: {w}" for o in outcomes for w in o.warnings
    ]
    return result


def camera_joint_dot_std_mm(o: PhotoOutcome) -> tuple[float, int] | None:
    """(predicted RMS length of the floor error at the camera's measured dots, mm; number of dots)
    from its (10, 10) covariance; None without one (or when the dots are not on a floor plane)."""
    if o.status != "ok" or o.camera_cov is None or o.correspondences is None:
        return None
    if o.survey_photo.board_pose is not None:  # its dots are on a board, not on the floor
        return None
    if np.ptp(o.correspondences.points_world_m[:, 2]) > 1e-9:
        return None
    from .plan.prediction import backprojection_std_mm

    uv = np.asarray(o.correspondences.points_px, dtype=float)
    assert o.camera is not None  # status ok
    _, std = backprojection_std_mm(
        o.camera, o.camera_cov, len(o.camera_cov), uv[np.all(np.isfinite(uv), axis=1)], per_axis=False
    )
    return (float(np.sqrt(np.mean(std**2))), len(std)) if len(std) else None
