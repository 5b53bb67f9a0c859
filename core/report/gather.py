"""The report's view of a calibration: cameras, truth, predictions and placements gathered from the
result, the pipeline run and the optional inputs (see :mod:`core.report`), and the accuracy numbers
against the truth."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TypeGuard

import numpy as np

from ..errors import InputError
from ..geometry.camera_model import TsaiCamera
from ..sim.scoring import world_errors_mm as _world_errors_mm


# ----------------------------------------------------------------------------- gathered data
@dataclass(frozen=True, eq=False)
class _Cam:
    """One camera as the report sees it."""

    name: str
    status: str
    error: str | None
    entry: dict
    colour_bgr: tuple[int, int, int]
    camera: TsaiCamera | None = None
    points_px: np.ndarray | None = None  # (N, 2) observed dots
    residuals_px: np.ndarray | None = None  # (N, 2) observed minus predicted
    residual_source: str = ""
    figure: str | None = None  # residual figure (data URI)
    used: np.ndarray | None = None  # (N,) bool: used by the final solve (False: excluded as a fault)
    image_path: str | None = None  # the photo, when the survey had one
    camera_cov: np.ndarray | None = None  # PhotoOutcome.camera_cov: (10, 10) to (12, 12)
    centre_cov_m2: np.ndarray | None = None  # (3, 3) centre covariance, world, m^2
    sigma_px: float | None = None  # the photo's dot noise (the network's sigma)


@dataclass(frozen=True, eq=False)
class _Truth:
    cameras: dict = field(default_factory=dict)
    points_world_m: dict = field(default_factory=dict)
    placements: dict = field(default_factory=dict)


def _colour(i: int) -> tuple[int, int, int]:
    """BGR colour of camera i (Okabe-Ito, colour-blind safe, cycled)."""
    from .drawing import camera_colour

    return camera_colour(i)


def _hex(bgr) -> str:
    return f"#{bgr[2]:02x}{bgr[1]:02x}{bgr[0]:02x}"


def _finite(v: object) -> TypeGuard[float]:
    return isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) and math.isfinite(v)


def _vec(v, n: int) -> np.ndarray | None:
    """A finite (n,) float array, or None."""
    if v is None:
        return None
    try:
        a = np.asarray(v, dtype=float).ravel()
    except (TypeError, ValueError):
        return None
    return a if a.size == n and np.all(np.isfinite(a)) else None


def _pts(v, dim: int) -> np.ndarray | None:
    if v is None:
        return None
    a = np.asarray(v, dtype=float)
    if a.size % dim:
        raise InputError(f"expected an (N, {dim}) array, got shape {a.shape}")
    return a.reshape(-1, dim)


def _gather_cameras(result: dict, run, network: Mapping | None) -> list[_Cam]:
    outcomes = {o.name: o for o in (run.photos if run is not None else ())}
    net_res = dict((network or {}).get("residuals_px") or {})
    net_pts = dict((network or {}).get("points_px") or {})
    net_used = dict((network or {}).get("used") or {})
    net = getattr(run, "network", None) if run is not None else None
    cov = getattr(net, "covariance", None) if net is not None else None
    centre_cov = {}
    if cov is not None and getattr(cov, "camera_centre_cov_m2", None) is not None:
        centre_cov = {n: np.asarray(cov.camera_centre_cov_m2[j]) for j, n in enumerate(cov.photo_names)}
    sigma = None
    if net is not None and _finite(getattr(net, "sigma_px", None)):
        sigma = float(net.sigma_px)
    elif _finite((result.get("summary") or {}).get("sigma_px")):
        sigma = float(result["summary"]["sigma_px"])
    cams = []
    for i, c in enumerate(result.get("cameras") or []):
        if not isinstance(c, Mapping):
            raise InputError("must be a JSON object {...}", path="<result>", field=f"cameras[{i}]")
        name = str(c.get("name", f"camera {i}"))
        status = str(c.get("status", "failed"))
        camera = None
        if status == "ok":
            try:
                camera = TsaiCamera.from_dict(c)
            except (KeyError, TypeError, ValueError) as exc:
                raise InputError(
                    f"is not a valid calibrated camera ({exc})", path="<result>", field=f"cameras[{i}]"
                ) from None
        pts = res = None
        source = ""
        o = outcomes.get(name)
        if camera is not None and name in net_res:
            res = _pts(net_res[name], 2)
            pts = _pts(net_pts.get(name), 2)
            if pts is None and o is not None and o.correspondences is not None:
                pts = np.asarray(o.correspondences.points_px, dtype=float).reshape(-1, 2)
            source = "after the joint solve"
            if pts is None or len(pts) != len(res):  # type: ignore[arg-type]  # res: net_res holds the name
                pts = res = None
        elif camera is not None and o is not None and o.correspondences is not None:
            corr = o.correspondences
            pts = np.asarray(corr.points_px, dtype=float).reshape(-1, 2)
            tsai = o.tsai
            if tsai is not None and o.camera is tsai.camera and len(tsai.residuals_px) == len(pts):
                res = np.asarray(tsai.residuals_px, dtype=float).reshape(-1, 2)
                source = "of the per-camera Tsai solve"
            else:
                res = pts - camera.project(np.asarray(corr.points_world_m, dtype=float))
                source = "of the final camera against the survey's dot positions"
        used = None
        if res is not None and name in net_used:
            u = np.asarray(net_used[name], bool).ravel()
            used = u if len(u) == len(res) else None
        if res is not None and used is None:
            used = np.ones(len(res), bool)
        sigma_c = sigma
        if sigma_c is None and o is not None and o.tsai is not None and _finite(getattr(o.tsai, "sigma_px", None)):
            sigma_c = float(o.tsai.sigma_px)
        cams.append(
            _Cam(
                name,
                status,
                c.get("error"),
                dict(c),
                _colour(i),
                camera,
                pts,
                res,
                source,
                used=used,
                image_path=(o.survey_photo.image_path if o is not None else None),
                camera_cov=(o.camera_cov if o is not None and camera is not None else None),
                centre_cov_m2=centre_cov.get(name),
                sigma_px=sigma_c,
            )
        )
    return cams


def _gather_truth(truth) -> _Truth:
    if truth is None:
        return _Truth()
    if not isinstance(truth, Mapping):
        raise InputError("truth must be {camera name: TsaiCamera} or {'cameras': {...}, 'points_world_m': {...}}")
    if isinstance(truth.get("cameras"), Mapping):
        cams = dict(truth["cameras"])
        pts = {k: _pts(v, 3) for k, v in dict(truth.get("points_world_m") or {}).items()}
        pl_raw = truth.get("placements") or {}
    else:
        cams, pts, pl_raw = dict(truth), {}, {}
    for k, v in cams.items():
        if not isinstance(v, TsaiCamera):
            raise InputError(f"truth camera {k!r} must be a TsaiCamera, got {type(v).__name__}")
    placements = {}
    items = pl_raw.items() if isinstance(pl_raw, Mapping) else ((getattr(p, "id", None), p) for p in pl_raw)
    for pid, p in items:
        corner = _vec(p.get("corner_m") if isinstance(p, Mapping) else getattr(p, "corner_m", None), 2)
        yaw = p.get("yaw_deg", 0.0) if isinstance(p, Mapping) else getattr(p, "yaw_deg", 0.0)
        if pid is not None and corner is not None:
            placements[str(pid)] = (corner, float(yaw))
    return _Truth(cams, pts, placements)


def _gather_predicted(predicted) -> dict[str, dict]:
    if predicted is None:
        return {}
    if not isinstance(predicted, Mapping):
        raise InputError("predicted must be {camera name: std dict} or {'cameras': [{'name', 'std'}]}")
    if isinstance(predicted.get("cameras"), list):
        return {str(c.get("name")): dict(c.get("std") or {}) for c in predicted["cameras"] if isinstance(c, Mapping)}
    out = {}
    for k, v in predicted.items():
        if isinstance(v, Mapping):
            std = v.get("std")
            out[str(k)] = dict(std) if isinstance(std, Mapping) else dict(v)
    return out


def _gather_placements(result: dict, network: Mapping | None, run) -> list[dict]:
    by_id: dict[str, dict] = {}
    order: list[str] = []
    for src in (result.get("placements") or [], (network or {}).get("placements") or []):
        for p in src:
            if not isinstance(p, Mapping) or p.get("id") is None:
                continue
            pid = str(p["id"])
            if pid not in by_id:
                by_id[pid] = {}
                order.append(pid)
            by_id[pid].update(p)
    kinds = {}
    if run is not None and getattr(run, "survey", None) is not None:
        kinds = {p.id: p.kind for p in run.survey.placements}
    out = []
    for pid in order:
        p = by_id[pid]
        p.setdefault("kind", kinds.get(pid, "dotted"))
        out.append(p)
    return out


def _site_parts(site) -> tuple[np.ndarray | None, np.ndarray, list[tuple[str, np.ndarray]]]:
    """(floor polygon (N, 2) or None, walls (K, 2, 2), [(planned camera name, position (3,))])."""
    if site is None:
        return None, np.zeros((0, 2, 2)), []
    get = site.get if isinstance(site, Mapping) else (lambda k, d=None: getattr(site, k, d))
    floor = get("floor_m", None)
    floor = None if floor is None or len(floor) == 0 else np.asarray(floor, dtype=float).reshape(-1, 2)
    walls = get("walls_m", None)
    walls = (
        np.zeros((0, 2, 2)) if walls is None or len(walls) == 0 else np.asarray(walls, dtype=float).reshape(-1, 2, 2)
    )
    planned = []
    for c in get("cameras", None) or ():
        name = c.get("name") if isinstance(c, Mapping) else getattr(c, "name", None)
        pos = _vec(c.get("position_m") if isinstance(c, Mapping) else getattr(c, "position_m", None), 3)
        if name is not None and pos is not None:
            planned.append((str(name), pos))
    return floor, walls, planned


# ----------------------------------------------------------------------------- numbers
def _truth_points(c: _Cam, truth: _Truth, run) -> tuple[np.ndarray | None, str]:
    if c.name in truth.points_world_m and truth.points_world_m[c.name] is not None:
        return truth.points_world_m[c.name], "true dot positions"
    if run is not None:
        for o in run.photos:
            if o.name == c.name and o.correspondences is not None:
                return np.asarray(o.correspondences.points_world_m, float).reshape(-1, 3), "survey dot positions"
    true = truth.cameras.get(c.name)
    if true is None:
        return None, ""
    w, h = true.image_size_wh
    uu, vv = np.meshgrid(np.linspace(0.05 * w, 0.95 * w, 9), np.linspace(0.05 * h, 0.95 * h, 7))
    W = true.backproject_to_plane(np.column_stack([uu.ravel(), vv.ravel()]), 0.0)
    return W[np.all(np.isfinite(W), axis=1)], "floor points seen by the true camera"


def _std_pos_m(std: Mapping | None) -> np.ndarray | None:
    return _vec((std or {}).get("position_m"), 3)


def _std_scalar(std: Mapping | None, key: str) -> float | None:
    v = (std or {}).get(key)
    return float(v) if _finite(v) else None


@dataclass(frozen=True)
class _Accuracy:
    name: str
    centre_err_m: np.ndarray
    pos_std_m: np.ndarray | None
    f_err_mm: float
    f_std_mm: float | None
    k_err: float
    k_std: float | None
    world_err_mm: np.ndarray
    world_source: str


def _accuracy(cams: Sequence[_Cam], truth: _Truth, predicted: dict, run) -> list[_Accuracy]:
    out = []
    for c in cams:
        true = truth.cameras.get(c.name)
        if c.camera is None or true is None:
            continue
        std = predicted.get(c.name, c.entry.get("std") or {})
        W, src = _truth_points(c, truth, run)
        we = _world_errors_mm(c.camera, true, W) if W is not None and len(W) else np.zeros(0)
        out.append(
            _Accuracy(
                c.name,
                c.camera.position_m - true.position_m,
                _std_pos_m(std),
                c.camera.f_mm - true.f_mm,
                _std_scalar(std, "f_mm"),
                c.camera.kappa1_per_mm2 - true.kappa1_per_mm2,
                _std_scalar(std, "kappa1_per_mm2"),
                we,
                src,
            )
        )
    return out
