"""Survey + per-camera Tsai outcomes -> the joint network solve (core.calib.network_solver) -> outcomes.

The per-camera Tsai solutions on nominal placements are the initial guess (Pedersini et al.
1999: SVSC before MVSC/MVMC). Photos whose per-camera solve failed are left out of the joint
solve (they keep their failure); the joint solve's exclusions (wrong photo, knocked tile, bad
dots) come back as faults in the result's summary and as failed cameras.

Sanity checks (no silently wrong camera): the lens prior of a photo whose survey focal length
the photo contradicts is centred on the photo's own estimate (core.pipeline.focal_check), and the
joint answer is rejected, with the per-camera answers kept and the reason given, when

- its residuals are more than :data:`JOINT_RMS_RATIO_MAX` times (and :data:`JOINT_RMS_EXCESS_PX`
  more than) those of the same photos solved alone;
- it puts a camera's principal point outside its image;
- it moves a camera centre more than :data:`JOINT_MOVE_MAX_M` and 10 single-view stds from the
  photo's own solution carried along by the tiles of its step (the photo alone is solved on the
  nominal tiles; the joint solve moves those tiles by the chain's drift, metres on a long chain
  without a surveyed tile, and the camera with them).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from ..errors import DominoError, InputError
from ..geometry.conventions import image_centre_px
from ..target import yaw_matrix
from .network_solver import NetworkOptions, NetworkPhoto, NetworkProblem, solve_network
from .uncertainty import relative_dot_scale

if TYPE_CHECKING:
    from collections.abc import Sequence

    from ..calib.network_solver import NetworkResult
    from ..io.survey import Survey
    from ..pipeline import PhotoOutcome, PipelineOptions, PipelineRun
    from ..progress import ProgressFn
    from ..target import DominoTarget, Placement

#: The joint solve is rejected when its pooled RMS is more than this many times the per-camera one...
JOINT_RMS_RATIO_MAX = 3.0
#: ... and more than this many pixels above it (noise-free data has tiny RMS on both sides).
JOINT_RMS_EXCESS_PX = 0.5
#: ... or when it moves a camera centre this far (m) from the photo's own solution (and 10 stds).
JOINT_MOVE_MAX_M = 1.0


def grid_order_points(outcome: PhotoOutcome) -> np.ndarray:
    """(rows*cols, 2) measured pixels in the survey grid's (r, c) row-major order, NaN = not seen."""
    grid = outcome.survey_photo.grid
    corr = outcome.correspondences
    assert grid is not None and corr is not None  # a photo with a grid, solved
    out = np.full((grid.n_points, 2), np.nan)
    idx = corr.grid_rc[:, 0] * grid.cols + corr.grid_rc[:, 1]
    out[idx] = corr.points_px
    return out


def grid_order_sigmas(outcome: PhotoOutcome) -> np.ndarray | None:
    """(rows*cols,) each used dot's own std, px, in the survey grid's (r, c) order (NaN = not used),
    from the outcome's ``points_sigma_px``; None when it has none."""
    grid = outcome.survey_photo.grid
    corr = outcome.correspondences
    if outcome.points_sigma_px is None or grid is None or corr is None:
        return None
    out = np.full(grid.n_points, np.nan)
    out[corr.grid_rc[:, 0] * grid.cols + corr.grid_rc[:, 1]] = outcome.points_sigma_px[corr.finder_idx]
    return out


def _nominal_pp(c) -> tuple[float, float]:
    """The survey camera's nominal principal point (its ``principal_point_px``, else the image centre)."""
    return tuple(c.principal_point_px) if c.principal_point_px is not None else image_centre_px(c.image_size_wh)


def _focal_prior(o) -> float | None:
    """The lens value the joint solve starts from: the survey's, or the photo's own when the photo
    contradicts the survey (core.pipeline.focal_check)."""
    fs = getattr(o, "focal_start_mm", None)
    return fs if fs is not None else o.survey_photo.focal_length_mm


def fitted_sx(outcomes: Sequence[PhotoOutcome]) -> dict[str, bool]:
    """Whether the joint solve fits each physical camera's ``sx`` (the survey's ``fit_sx``,
    docs/file_format.md): as given when given; absent, where its solved photos see the target from
    two or more poses (photos of a camera that moves, or a fixed camera's distinct ``board_pose``
    ids), which determine the aspect. By ``physical_camera_id``."""
    poses: dict[str, set] = {}
    given: dict[str, bool] = {}
    for o in outcomes:
        c = o.survey_photo
        cid = c.physical_camera_id
        if c.fit_sx is not None:
            given[cid] = c.fit_sx
        if o.status == "ok":
            poses.setdefault(cid, set()).add(c.board_pose if c.fixed_pose else c.name)
    return {cid: given.get(cid, len(views) >= 2) for cid, views in poses.items()}


def build_problem(survey: Survey, outcomes: Sequence[PhotoOutcome]) -> tuple[NetworkProblem, list[int]]:
    """The network problem of the solved photos; returns it and their outcome indices."""
    photos, used = [], []
    fit_sx = fitted_sx(outcomes)
    for i, o in enumerate(outcomes):
        if o.status != "ok":
            continue
        c = o.survey_photo
        assert o.camera is not None and o.correspondences is not None  # status ok
        if c.grid is not None:
            ph = NetworkPhoto(
                name=c.name,
                initial_camera=o.camera,
                points_px=grid_order_points(o),
                points_sigma_px=grid_order_sigmas(o),
                grid=c.grid,
                step=c.step,
                camera_id=c.physical_camera_id,
                focal_length_mm=_focal_prior(o),
                fit_principal_point=c.fit_principal_point,
                principal_point_prior_px=_nominal_pp(c),
                principal_point_std_px=c.principal_point_std_px,
                fixed_pose=c.fixed_pose,
                board_pose=c.board_pose,
                lens_model=c.lens_model,
                fit_sx=fit_sx[c.physical_camera_id],
            )
        else:
            ph = NetworkPhoto(
                name=c.name,
                initial_camera=o.camera,
                points_px=o.correspondences.points_px,
                points_sigma_px=(
                    None if o.points_sigma_px is None else o.points_sigma_px[o.correspondences.finder_idx]
                ),
                points_world_m=o.correspondences.points_world_m,
                camera_id=c.physical_camera_id,
                focal_length_mm=_focal_prior(o),
                fit_principal_point=c.fit_principal_point,
                principal_point_prior_px=_nominal_pp(c),
                principal_point_std_px=c.principal_point_std_px,
                fixed_pose=c.fixed_pose,
                lens_model=c.lens_model,
                fit_sx=fit_sx[c.physical_camera_id],
            )
        photos.append(ph)
        used.append(i)
    placements = held_out_placements(survey.placements, survey.target)
    return NetworkProblem(photos=tuple(photos), placements=placements, target=survey.target), used


def held_out_placements(placements: Sequence[Placement], target: DominoTarget) -> tuple:
    """The placements as the solve sees them: a check tile (``check_only``) is held out.

    Its measured pose must not reach the solve, so it becomes an ordinary laid tile: not
    surveyed, the solver's default adjoinment sigmas, and its nominal pose snapped back onto
    the dot lattice of the first tile it adjoins (whole pitches, yaw to 90 degrees: the planned
    pose the measurement only approximates). A check tile adjoining nothing keeps its measured
    pose as the starting point only (it then has no prior at all).
    """
    by_id = {p.id: p for p in placements}
    pitch = np.array([target.pitch_length_m, target.pitch_width_m])
    out = []
    for p in placements:
        if not p.check_only:
            out.append(p)
            continue
        q = next((by_id[a] for a in p.adjoins if a in by_id and not by_id[a].check_only), None)
        corner, yaw = np.asarray(p.corner_m, float), p.yaw_deg
        if q is not None:
            rel = yaw_matrix(-q.yaw_deg) @ (corner - np.asarray(q.corner_m, float))
            corner = np.asarray(q.corner_m, float) + yaw_matrix(q.yaw_deg) @ (np.round(rel / pitch) * pitch)
            yaw = q.yaw_deg + 90.0 * round((p.yaw_deg - q.yaw_deg) / 90.0)
        out.append(
            dataclasses.replace(
                p, corner_m=tuple(corner), yaw_deg=float(yaw), surveyed=False, sigma_m=None, sigma_yaw_deg=None
            )
        )
    return tuple(out)


def check_tile_summary(survey: Survey, result_placements: Sequence[dict], *, default_sigma_m: float = 0.002) -> dict:
    """The error at the check tiles: solved pose against the measured one (surveyors' check points).

    For every ``check_only`` placement of ``survey`` found in ``result_placements`` (the result's
    ``placements``, solved poses), the error is measured at the tile's four outline corners
    (solved minus measured, world x, y): its RMS length is the tile's check error. The expected
    RMS length is sqrt(2 (sigma_meas^2) + sx^2 + sy^2), from the measurement sigma (the
    placement's ``sigma_m``, else ``default_sigma_m``) and the solve's std of the tile. The check
    tiles' entries of ``result_placements`` get ``"check_only": true``.

    Returns:
        {} without check tiles; else ``{"check_error_rms_mm": pooled RMS length over the check
        tiles' corners, "check_measurement_rms_mm": the tape's share (RMS length of the
        measurement error), "check_tiles": [{"id", "error_rms_mm", "dx_mm", "dy_mm" (corner
        error), "dyaw_deg", "expected_rms_mm", "measurement_rms_mm"}]}``.
    """
    solved = {str(p.get("id")): p for p in result_placements or ()}
    for p in survey.placements:  # the result says which tiles were held out
        if p.check_only and p.id in solved:
            solved[p.id]["check_only"] = True
    tiles, sq, meas_sq = [], [], []
    for p in survey.placements:
        if not p.check_only or p.id not in solved or solved[p.id].get("corner_m") is None:
            continue
        s = solved[p.id]
        L, W = survey.target.tile_size_m(p.kind)
        box = np.array([[0, 0], [L, 0], [L, W], [0, W]], float)
        est = p.local_to_world_m(box, corner_m=s["corner_m"], yaw_deg=float(s.get("yaw_deg") or 0.0))
        d_mm = (est - p.local_to_world_m(box)) * 1000.0
        err = float(np.sqrt(np.mean(np.sum(d_mm**2, axis=1))))
        sig = p.sigma_m if p.sigma_m is not None else default_sigma_m
        std = np.asarray(s.get("std_xy_m") or [s.get("std_m") or 0.0] * 2, float)
        meas = float(np.sqrt(2.0) * sig * 1000.0)
        expected = float(np.sqrt(meas**2 + np.sum((std * 1000.0) ** 2)))
        tiles.append(
            {
                "id": p.id,
                "measured_corner_m": list(p.corner_m),
                "measured_yaw_deg": p.yaw_deg,
                "error_rms_mm": err,
                "dx_mm": float(d_mm[0, 0]),
                "dy_mm": float(d_mm[0, 1]),
                "dyaw_deg": float(s.get("yaw_deg") or 0.0) - p.yaw_deg,
                "expected_rms_mm": expected,
                "measurement_rms_mm": meas,
            }
        )
        sq.append(err**2)
        meas_sq.append(meas**2)
    if not tiles:
        return {}
    return {
        "check_error_rms_mm": float(np.sqrt(np.mean(sq))),
        "check_measurement_rms_mm": float(np.sqrt(np.mean(meas_sq))),
        "check_tiles": tiles,
    }


def solve_joint(
    survey: Survey, outcomes: list[PhotoOutcome], options: PipelineOptions, *, progress: ProgressFn | None = None
) -> tuple[list[PhotoOutcome], NetworkResult | None, str | None]:
    """Refine the solved cameras and all placements jointly.

    Returns:
        (outcomes, NetworkResult or None, error sentence or None). A joint solve that cannot run
        (no photo solved, or the network cannot be determined) leaves the per-camera outcomes as
        they are and says why; InputError (an inconsistent survey) propagates.
    """
    problem, used = build_problem(survey, outcomes)
    if not problem.photos:
        return outcomes, None, "no photo could be solved on its own, so there is no network to refine"
    sigma = options.sigma_px if options.sigma_px is not None else survey.sigma_px
    net_opts = NetworkOptions(sigma_px=sigma)
    lens_notes: dict[str, str] = {}
    for _ in range(2):
        try:
            net = solve_network(problem, net_opts, progress=progress)
        except InputError as exc:
            raise InputError(str(exc), path=survey.path) from None
        except DominoError as exc:
            return outcomes, None, f"joint solve failed, per-camera results kept: {exc}"
        except Exception as exc:  # noqa: BLE001 - the per-camera answers stand on their own
            return outcomes, None, f"joint solve failed ({type(exc).__name__}: {exc}), per-camera results kept"
        contradicted = _lens_priors_contradicted(problem, net, net_opts)
        if not contradicted or lens_notes:
            break
        # the network's data pull some lenses far from the survey's value: solve again without it
        lens_notes = contradicted
        drop = {problem.photos[j].camera_id or problem.photos[j].name for j in _photo_idx(problem, contradicted)}
        problem = dataclasses.replace(
            problem,
            photos=tuple(
                dataclasses.replace(ph, focal_length_mm=None) if (ph.camera_id or ph.name) in drop else ph
                for ph in problem.photos
            ),
        )
    problem_msg = check_joint(outcomes, used, net)
    if problem_msg is not None:
        return outcomes, None, f"the joint solve was rejected, per-camera results kept: {problem_msg}"
    outcomes = list(outcomes)
    faults_by_photo: dict[str, list[str]] = {}
    for f in net.faults:
        if f.photo:
            faults_by_photo.setdefault(f.photo, []).append(f.message)
    cov = net.covariance
    for j, i in enumerate(used):
        o = outcomes[i]
        name = net.photo_names[j]
        if net.photo_status[j] != "ok":
            msg = "; ".join(faults_by_photo.get(name, [])) or "excluded by the joint solve"
            outcomes[i] = dataclasses.replace(o, status="failed", error=f"excluded by the joint solve: {msg}")
            continue
        std = dict(o.std)
        if cov is not None:
            std.update(
                {
                    "position_m": cov.camera_centre_std_m[j].tolist(),
                    "f_mm": float(cov.f_std_mm[j]),
                    "kappa1_per_mm2": float(cov.kappa1_std_per_mm2[j]),
                }
            )
            ic = np.asarray(cov.intrinsics_cov[j])
            held_pp = float(cov.held_principal_point_std_px[j]) if cov.held_principal_point_std_px is not None else 0.0
            sx_fitted = problem.photos[j].fit_sx
            # held parameters: their assumed std counted in the others (docs/file_format.md)
            if held_pp > 0:
                std["principal_point_held_px"] = [held_pp, held_pp]
            elif ic[2, 2] > 0:
                std["principal_point_px"] = [float(np.sqrt(ic[2, 2])), float(np.sqrt(ic[3, 3]))]
            if ic[5, 5] > 0:  # fitted (fit_sx), or held and considered
                std["sx" if sx_fitted else "sx_held"] = float(np.sqrt(ic[5, 5]))
            if held_pp > 0 or (ic[5, 5] > 0 and not sx_fitted):
                assert cov.camera_centre_cov_held_m2 is not None  # filled with the held std
                std["position_held_m"] = np.sqrt(np.diag(cov.camera_centre_cov_held_m2[j])).tolist()
            if ic[4, 4] > 0:
                std["kappa2_per_mm4"] = float(np.sqrt(ic[4, 4]))
            cam = net.cameras[j]  # f_px = f sx / dx' (OpenCV's fx): sx's share where it is fitted
            g = np.array([cam.sx, 0.0, 0.0, 0.0, 0.0, cam.f_mm]) / float(cam.pixel_size_mm[0])
            std["f_px"] = float(np.sqrt(max(g @ ic @ g, 0.0)))
        cam_cov = cov.camera_cov[j] if cov is not None and cov.camera_cov is not None else o.camera_cov
        note = lens_notes.get(name) or _lens_disagreement(o, net.cameras[j], std.get("f_mm"))
        outcomes[i] = dataclasses.replace(
            o,
            warnings=o.warnings + ((note,) if note and not any("focal_length_mm" in w for w in o.warnings) else ()),
            camera=net.cameras[j],
            std=std,
            camera_cov=cam_cov,
            rms_px=float(net.rms_px[j]),
            rms_weighted_px=(
                float(net.rms_weighted_px[j])
                if net.rms_weighted_px is not None and relative_dot_scale(problem.photos[j].points_sigma_px) is not None
                else None
            ),
            max_px=float(net.max_px[j]),
            n_points=int(net.n_points[j]),
        )
    return outcomes, net, None


#: A photo's lens prior is contradicted when the joint solve puts f more than this many prior stds
#: from the survey's focal_length_mm: the joint solve is then repeated without that prior.
LENS_PRIOR_K = 3.0


def _photo_idx(problem, names) -> list[int]:
    return [j for j, ph in enumerate(problem.photos) if ph.name in names]


def _lens_priors_contradicted(problem, net, net_opts) -> dict[str, str]:
    """{photo name: warning} for the photos whose survey focal length the network contradicts
    (a single view may be too weak to say so on its own: core.pipeline.focal_check)."""
    rel = net_opts.focal_prior_rel_std
    out: dict[str, str] = {}
    if rel is None:
        return out
    for j, ph in enumerate(problem.photos):
        f_nom = ph.focal_length_mm
        if f_nom is None or net.photo_status[j] != "ok":
            continue
        f = float(net.cameras[j].f_mm)
        if abs(f - f_nom) > LENS_PRIOR_K * rel * f_nom:
            out[ph.name] = (
                f"the network of photos says f = {f:.3g} mm although the survey's focal_length_mm = {f_nom:.3g} "
                f"held it back; the joint solve was repeated without that value: fix focal_length_mm"
            )
    return out


def _lens_disagreement(o, cam, f_std_joint) -> str | None:
    """A warning when the joint solve's f and the photo's own (single-view) f disagree: more than
    20 % and 2 combined stds (a weak view the lens prior decided: check focal_length_mm)."""
    if o.tsai is None or "f_mm" not in o.tsai.param_names:
        return None
    f_own, f_joint = float(o.tsai.camera.f_mm), float(cam.f_mm)
    s_own = float(o.tsai.std_of("f_mm"))
    s_joint = float(f_std_joint) if f_std_joint is not None and np.isfinite(f_std_joint) else 0.0
    diff = abs(f_joint - f_own)
    if diff > 0.2 * f_own and diff > 2.0 * float(np.hypot(s_own, s_joint)):
        return (
            f"the joint solve puts f at {f_joint:.3g} mm, the photo alone at {f_own:.3g} mm (std {s_own:.2g}): "
            "a weak view decided by the survey's focal_length_mm; check it"
        )
    return None


def check_joint(outcomes: Sequence[PhotoOutcome], used: list[int], net: NetworkResult) -> str | None:
    """Why the joint answer must not be used (module docstring), or None when it passes."""
    from ..pipeline import principal_point_inside

    ok = [j for j in range(len(used)) if net.photo_status[j] == "ok"]
    if not ok:
        return None  # nothing of it is used: every photo's exclusion is reported as its failure
    own = [outcomes[used[j]] for j in ok]
    n_own = sum(o.n_points for o in own)
    rms_own = float(np.sqrt(sum((o.rms_px or 0.0) ** 2 * o.n_points for o in own) / max(n_own, 1)))
    n_j = sum(int(net.n_points[j]) for j in ok)
    rms_joint = float(np.sqrt(sum(float(net.rms_px[j]) ** 2 * int(net.n_points[j]) for j in ok) / max(n_j, 1)))
    if rms_joint > JOINT_RMS_RATIO_MAX * rms_own and rms_joint > rms_own + JOINT_RMS_EXCESS_PX:
        return (
            f"its residuals ({rms_joint:.2f} px RMS) are {rms_joint / max(rms_own, 1e-12):.0f} times those of the same "
            f"photos solved alone ({rms_own:.3f} px): the survey's lens values, placements or steps do not fit the "
            "photos; check focal_length_mm, pixel_size_mm, the placements and each photo's step"
        )
    for j in ok:
        cam = net.cameras[j]
        if not principal_point_inside(cam):
            cx, cy = cam.principal_point_px
            return f"it puts {net.photo_names[j]}'s principal point at ({cx:.0f}, {cy:.0f}) px, outside the image"
        o = outcomes[used[j]]
        if o.survey_photo.board_pose is not None:  # its own solution is relative to its board
            continue
        own = _carried_by_tiles(net, o.survey_photo.step, np.asarray(o.camera.position_m, dtype=float))  # type: ignore[union-attr]  # status ok
        moved = float(np.linalg.norm(np.asarray(cam.position_m) - own))
        std = float(np.linalg.norm(o.std.get("position_m") or [0.0])) if o.std else 0.0
        if moved > JOINT_MOVE_MAX_M and moved > 10.0 * std:
            return (
                f"it moves {net.photo_names[j]} {moved:.2f} m from where its photo alone puts it (std {std:.3f} m): "
                "check that photo's grid, step and focal_length_mm"
            )
    return None


def _carried_by_tiles(net, step, centre_m: np.ndarray) -> np.ndarray:
    """A camera centre (3,) solved on the nominal tiles of ``step``, moved as the joint solve moved
    those tiles (the mean over its dotted tiles of each tile's rigid motion, nominal -> refined)."""
    moved = []
    for p, q in zip(getattr(net, "nominal_placements", ()), getattr(net, "placements", ())):
        if step is None or step not in (p.steps or ()) or p.kind != "dotted" or p.id != q.id:
            continue
        d = np.radians(q.yaw_deg - p.yaw_deg)
        r = np.array([[np.cos(d), -np.sin(d)], [np.sin(d), np.cos(d)]])
        moved.append(r @ (centre_m[:2] - np.asarray(p.corner_m)) + np.asarray(q.corner_m))
    if not moved:
        return centre_m
    return np.array([*np.mean(moved, axis=0), centre_m[2]])


def network_result_parts(net: NetworkResult) -> tuple[list[dict], dict]:
    """(result ``placements`` list, extra ``summary`` fields) of a NetworkResult."""
    cov = net.covariance
    ids = list(cov.placement_ids) if cov is not None else []
    out = []
    for k, p in enumerate(net.placements):
        nom = net.nominal_placements[k]
        d = {
            "id": p.id,
            "kind": p.kind,
            "corner_m": list(p.corner_m),
            "yaw_deg": p.yaw_deg,
            "nominal_corner_m": list(nom.corner_m),
            "nominal_yaw_deg": nom.yaw_deg,
            "correction_mm": net.corrections_mm[k].tolist(),
            "correction_yaw_deg": float(net.corrections_yaw_deg[k]),
            "anchor": p.id in net.anchor_ids,
            "surveyed": bool(p.surveyed),
        }
        if p.check_only:  # held out of the solve (see held_out_placements)
            d["check_only"] = True
        if p.surveyed and p.sigma_m is not None:
            d["sigma_m"] = p.sigma_m
        if cov is not None and p.id in ids:
            q = ids.index(p.id)
            sx, sy = cov.placement_std_m[q]
            d.update(
                {
                    "std_m": float(max(sx, sy)),
                    "std_xy_m": [float(sx), float(sy)],
                    "std_yaw_deg": float(cov.placement_std_yaw_deg[q]),
                }
            )
        out.append(d)
    extra = {
        "sigma_px": net.sigma_px,
        "sigma_estimated": net.sigma_estimated,
        "dof_effective": net.dof_effective,
        "faults": [
            {
                "kind": f.kind,
                "message": f.message,
                "photo": f.photo,
                "placement": f.placement,
                "rc": list(f.rc) if f.rc is not None else None,
            }
            for f in net.faults
        ],
        "loop_closures": [
            {
                "placement": lc.placement,
                "adjoins": lc.adjoins,
                "n_adjoinments": lc.n_adjoinments,
                "gap_mm": np.asarray(lc.gap_mm).tolist(),
                "gap_yaw_deg": lc.gap_yaw_deg,
                "per_adjoinment_mm": lc.per_adjoinment_mm,
            }
            for lc in net.loop_closures
        ],
        "anchors": list(net.anchor_ids),
        "warnings": list(net.warnings),
        "joint_iterations": net.iterations,
        "joint_converged": bool(getattr(net, "converged", True)),
    }
    return out, extra


def board_poses_result(net: NetworkResult) -> list[dict]:
    """The result's ``board_poses``: every hand-held board's solved pose and its std
    (docs/file_format.md): ``std.rotation_deg`` (small rotations about the world axes) and
    ``std.t_world_board_m``; ``gauge`` for a board held at its initial pose (the world frame of a
    survey of boards only)."""
    cov = net.covariance
    ids = list(cov.board_ids) if cov is not None and cov.board_cov is not None else []
    out = []
    for bp in net.board_poses:
        d = {
            "id": bp.id,
            "R_world_board": np.asarray(bp.R_world_board).tolist(),
            "t_world_board_m": np.asarray(bp.t_world_board_m).tolist(),
            "gauge": bp.id in net.gauge_boards,
        }
        if bp.id in ids:
            var = np.clip(np.diag(cov.board_cov[ids.index(bp.id)]), 0.0, None)  # type: ignore[union-attr,index]  # ids is empty without them
            d["std"] = {
                "rotation_deg": np.degrees(np.sqrt(var[:3])).tolist(),
                "t_world_board_m": np.sqrt(var[3:]).tolist(),
            }
        out.append(d)
    return out


def network_report_inputs(run_: PipelineRun) -> dict | None:
    """The ``network`` input of core.report.write_report for a pipeline run solved jointly."""
    net = run_.network
    if net is None:
        return None
    d: dict = {"placements": run_.result.get("placements", []), "residuals_px": {}, "points_px": {}, "used": {}}
    for j, name in enumerate(net.photo_names):
        res = np.asarray(net.residuals_px[j])
        used = np.asarray(net.used[j], bool)
        o = next(o for o in run_.photos if o.name == name)
        if o.survey_photo.grid is not None and o.correspondences is not None:
            pts = grid_order_points(o)
        else:
            pts = o.correspondences.points_px if o.correspondences is not None else None
        if pts is None or len(pts) != len(res):
            continue
        keep = np.all(np.isfinite(pts), axis=1) & np.all(np.isfinite(res), axis=1)  # excluded dots too
        d["residuals_px"][name], d["points_px"][name], d["used"][name] = res[keep], pts[keep], used[keep]
    if net.loop_closures:
        lc = max(net.loop_closures, key=lambda c: float(np.hypot(*c.gap_mm)))
        d["loop_closure"] = {
            "gap_mm": list(lc.gap_mm),
            "gap_std_mm": list(lc.gap_std_mm),
            "n_adjoinments": lc.n_adjoinments,
            "per_adjoinment_mm": lc.per_adjoinment_mm,
        }
    return d
