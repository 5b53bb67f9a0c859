"""Export calibrated cameras to OpenCV (YAML) and COLMAP (text model), and import them back.

Size: over 800 lines on purpose: every conversion between our Tsai model and OpenCV / COLMAP
(the distortion fits, the pixel-offset and frame rules written once below) lives in one place, and
the two formats share the result access and the fit code.

Both exports read a result (docs/file_format.md ``domino-result/1``, a dict or the path of result.json)
and write only the cameras whose ``status`` is ``ok``. Frames and units are those of
:mod:`core.geometry.conventions`; what changes between the formats is written down here once:

OpenCV (``cv2.FileStorage`` YAML, :func:`export_opencv_yaml`)
    Per camera ``K`` (3x3 px), ``dist`` (1x5: k1, k2, p1, p2, k3), ``R`` (= ``R_cam_world``),
    ``t`` (= ``t_cam_world_m``, 3x1, metres), ``rvec`` (Rodrigues of R), ``image_size`` [W, H].
    OpenCV's pixel convention is ours ((0, 0) = centre of the top-left pixel, the convention of
    ``cv2.projectPoints``), so K is written unchanged. Tsai's radial model (a polynomial in the
    *distorted* radius, Tsai 1987 / Olsen & Hoover 2001 eq. A.12-A.14) has no exact OpenCV
    equivalent: ``dist`` is the result's ``opencv_dist`` (:meth:`TsaiCamera.to_opencv`, a
    least-squares fit over the image; exact when kappa1 = 0) and ``dist_fit_max_px`` says how far
    OpenCV's projection can be from Tsai's anywhere in the image. The exact Tsai parameters are
    written as extra nodes (``tsai_*``) so :func:`import_opencv_yaml` restores them exactly.

COLMAP (text model: cameras.txt, images.txt, points3D.txt, :func:`export_colmap_text`)
    One COLMAP camera per result camera. Model ``OPENCV`` (fx, fy, cx, cy, k1, k2, p1, p2) with
    k1, k2 the pixel-error least-squares fit of Tsai's distortion over the image (p1 = p2 = 0;
    ``PINHOLE`` or ``FULL_OPENCV`` on request). COLMAP puts (0, 0) at the top-left CORNER of the
    top-left pixel, so ``cx_colmap = Cx + 0.5`` and ``cy_colmap = Cy + 0.5``; fx, fy unchanged.
    images.txt stores ``cam_from_world`` as the unit quaternion (QW, QX, QY, QZ; Hamilton, w >= 0)
    of ``R_cam_world`` and (TX, TY, TZ) = ``t_cam_world_m`` (metres): COLMAP's camera frame is
    OpenCV's, so no axis flip. NAME is the camera name with white space replaced by ``_`` (COLMAP
    names cannot contain spaces). Each image gets an empty POINTS2D line; points3D.txt is empty.
    The exact Tsai parameters ride along in ``# domino-tsai {json}`` comment lines that COLMAP
    ignores; :func:`import_colmap_text` uses them when they still agree with the camera line
    (a file re-saved by COLMAP loses them and is converted back from the OpenCV parameters).

Importers return "TsaiCamera-like" dicts: the result's camera fields (``name``, ``status`` =
``ok``, ``model``, ``f_mm``, ``kappa1_per_mm2``, ``principal_point_px``, ``sx``, ``pixel_size_mm``,
``image_size_px``, ``R_cam_world``, ``t_cam_world_m``, ``position_m``, ``K_px``, ``opencv_dist``)
plus ``source`` (``"tsai"``: exact; ``"opencv"``: converted from OpenCV parameters),
``fit_max_px`` (largest image distance between the file's own model and the Tsai camera; 0 when
exact) and ``pixel_size_assumed`` (the file gave no pixel size: :data:`ASSUMED_PIXEL_SIZE_MM`
is used; projections do not depend on it). ``TsaiCamera.from_dict`` rebuilds a camera from one;
:func:`imported_result` wraps a list of them into a result dict.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InputError
from ..geometry.camera_model import TsaiCamera
from ..geometry.conventions import blender_matrix_world_from_cv
from ..geometry.transforms import matrix_to_rotvec, orthonormalize, quaternion_to_rotation, rotation_to_quaternion
from .survey import RESULT_FORMAT, atomic_write_text, load_result

if TYPE_CHECKING:
    from ..hints import ArrayLike, PathLike

#: ``format`` node of the OpenCV YAML export.
OPENCV_YAML_FORMAT = "domino-opencv/1"
#: Pixel size (dx', dy) used when an imported file does not give one (projections are unaffected).
ASSUMED_PIXEL_SIZE_MM = (0.005, 0.005)
#: Samples per image axis of the distortion fits and their error checks.
FIT_SAMPLES = 41
#: Relative agreement needed between a file's K and its embedded Tsai parameters to trust them.
_TSAI_AGREEMENT_REL = 1e-9
#: COLMAP camera models the importer understands (parameter names in COLMAP's order).
COLMAP_MODELS = {
    "SIMPLE_PINHOLE": ("f", "cx", "cy"),
    "PINHOLE": ("fx", "fy", "cx", "cy"),
    "SIMPLE_RADIAL": ("f", "cx", "cy", "k1"),
    "RADIAL": ("f", "cx", "cy", "k1", "k2"),
    "OPENCV": ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"),
    "FULL_OPENCV": ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"),
}
#: COLMAP's principal point minus ours, px (COLMAP: (0, 0) = top-left corner of the image).
COLMAP_PIXEL_OFFSET_PX = 0.5


# ----------------------------------------------------------------------------- result access
def _as_result(result: Mapping | str | Path) -> tuple[dict, str]:
    """(result dict, name shown in errors) from a dict or a result.json path."""
    if isinstance(result, (str, Path)):
        return load_result(result), str(result)
    if not isinstance(result, Mapping):
        raise InputError(f"expected a result dict (domino-result/1) or its path, got {type(result).__name__}")
    fmt = result.get("format")
    if fmt is not None and fmt != RESULT_FORMAT:
        raise InputError(
            f"is {fmt!r}, expected {RESULT_FORMAT!r} (is this a calibration result?)", path="<result>", field="format"
        )
    if not isinstance(result.get("cameras"), list):
        raise InputError("is missing or not a list: a result lists its cameras", path="<result>", field="cameras")
    return dict(result), "<result>"


def result_cameras(result: Mapping | str | Path) -> dict[str, TsaiCamera]:
    """The calibrated cameras of a result, by name (cameras with ``status == "ok"`` only).

    Args:
        result: a ``domino-result/1`` dict, or the path of a result.json.

    Returns:
        {camera name: TsaiCamera} in the result's order.

    Raises:
        InputError: the result or one ok camera entry is malformed (names the field).
    """
    data, shown = _as_result(result)
    out: dict[str, TsaiCamera] = {}
    for i, c in enumerate(data["cameras"]):
        if not isinstance(c, Mapping):
            raise InputError("must be a JSON object {...}", path=shown, field=f"cameras[{i}]")
        if c.get("status") != "ok":
            continue
        name = c.get("name")
        if not isinstance(name, str) or not name:
            raise InputError("is missing: every camera needs a name", path=shown, field=f"cameras[{i}].name")
        if name in out:
            raise InputError(
                f"{name!r} is used twice: camera names must be unique", path=shown, field=f"cameras[{i}].name"
            )
        try:
            out[name] = TsaiCamera.from_dict(c)
        except KeyError as exc:
            raise InputError(
                "is missing (needed to rebuild the camera)", path=shown, field=f"cameras[{i}].{exc.args[0]}"
            ) from None
        except (TypeError, ValueError) as exc:
            raise InputError(f"is not a valid camera: {exc}", path=shown, field=f"cameras[{i}]") from None
    return out


def _failed_cameras(data: dict) -> list[tuple[str, str]]:
    return [
        (str(c.get("name")), str(c.get("error") or "no reason given"))
        for c in data["cameras"]
        if isinstance(c, Mapping) and c.get("status") != "ok"
    ]


def _need_cameras(cams: dict, data: dict, shown: str) -> None:
    if not cams:
        n = len(data["cameras"])
        raise InputError(
            f"has no calibrated camera ({n} listed, none with status 'ok'): nothing to export; "
            "fix the failed cameras first",
            path=shown,
            field="cameras",
        )


# ----------------------------------------------------------------------------- OpenCV model
def opencv_distort_normalized(xy_n: np.ndarray, dist: Sequence[float]) -> np.ndarray:
    """OpenCV's distortion of normalised undistorted coordinates (the model of ``cv2.projectPoints``).

    ``x'' = x' (1 + k1 r^2 + k2 r^4 + k3 r^6) / (1 + k4 r^2 + k5 r^4 + k6 r^6)
    + 2 p1 x' y' + p2 (r^2 + 2 x'^2)`` and likewise for y' (thin-prism and tilt terms not supported).

    Args:
        xy_n: (N, 2) normalised undistorted coordinates x_c / z_c, y_c / z_c.
        dist: OpenCV coefficients (k1, k2, p1, p2[, k3[, k4, k5, k6]]), 4, 5 or 8 values.

    Returns:
        (N, 2) normalised distorted coordinates.
    """
    d = np.zeros(8)
    dv = np.asarray(dist, dtype=float).ravel()
    if dv.size not in (4, 5, 8):
        raise ValueError(f"OpenCV distortion needs 4, 5 or 8 coefficients, got {dv.size}")
    d[: dv.size] = dv
    k1, k2, p1, p2, k3, k4, k5, k6 = d
    xy = np.asarray(xy_n, dtype=float).reshape(-1, 2)
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.column_stack([xd, yd])


def _image_samples_px(image_size_wh, n: int = FIT_SAMPLES) -> np.ndarray:
    w, h = image_size_wh
    uu, vv = np.meshgrid(np.linspace(-0.5, w - 0.5, n), np.linspace(-0.5, h - 0.5, n))
    return np.column_stack([uu.ravel(), vv.ravel()])


def _tsai_pairs(camera: TsaiCamera, n: int = FIT_SAMPLES) -> tuple[np.ndarray, np.ndarray]:
    """(x' undistorted, x'' distorted) normalised coordinates of Tsai's model over the image
    (pixels past the lens model's fold, which image no ray, left out)."""
    xy_d_mm = camera.pixel_to_sensor_distorted(_image_samples_px(camera.image_size_wh, n))
    xy_u_mm = camera.undistort_sensor(xy_d_mm)
    ok = np.all(np.isfinite(xy_u_mm), axis=1)
    return xy_u_mm[ok] / camera.f_mm, xy_d_mm[ok] / camera.f_mm


def opencv_fit_error_px(
    camera: TsaiCamera, dist: Sequence[float], *, n_samples: int = FIT_SAMPLES
) -> tuple[float, float]:
    """How far OpenCV's projection with ``camera.K_px`` and ``dist`` is from Tsai's, over the image.

    Every pixel of a regular n x n grid over the whole image (edges included) is taken as a Tsai
    (distorted) image point; its undistorted ray is re-distorted with OpenCV's model.

    Returns:
        (rms_px, max_px) image distance between the two models.
    """
    xu, xd = _tsai_pairs(camera, n_samples)
    xo = opencv_distort_normalized(xu, dist)
    e = (xo - xd) * np.array([camera.fx_px, camera.fy_px])
    norm = np.hypot(e[:, 0], e[:, 1])
    return float(np.sqrt(np.mean(norm**2))), float(np.max(norm))


def opencv_radial_fit(camera: TsaiCamera, n_radial: int = 3, *, n_samples: int = FIT_SAMPLES) -> np.ndarray:
    """OpenCV radial coefficients that best reproduce Tsai's distortion, in pixels.

    Linear least squares of the image-plane error ``f_px (x' (1 + sum_i k_i r'^(2i)) - x'')`` over
    an n x n grid covering the image (x' undistorted, x'' distorted normalised coordinates; Tsai's
    distortion is radial, so p1 = p2 = 0). Unlike :meth:`TsaiCamera.to_opencv`, which fits the
    radial factor, this weights each sample by its radius, i.e. minimises the pixel error: use it
    where fewer terms are available (COLMAP ``OPENCV`` has k1, k2 only).

    Args:
        camera: the Tsai camera.
        n_radial: number of radial terms, 1 (k1), 2 (k1, k2) or 3 (k1, k2, k3).

    Returns:
        (5,) OpenCV ``dist`` (k1, k2, p1, p2, k3) with unused terms 0 (all 0 when kappa1 = 0).
    """
    if n_radial not in (1, 2, 3):
        raise ValueError("n_radial must be 1, 2 or 3")
    dist = np.zeros(5)
    if not camera.is_distorted:
        return dist
    xu, xd = _tsai_pairs(camera, n_samples)
    r2 = np.sum(xu**2, axis=1)
    scale = np.array([camera.fx_px, camera.fy_px])
    cols = [(xu * (r2 ** (i + 1))[:, None] * scale).ravel() for i in range(n_radial)]
    A = np.column_stack(cols)
    b = ((xd - xu) * scale).ravel()
    k = np.linalg.lstsq(A, b, rcond=None)[0]
    dist[[0, 1, 4][:n_radial]] = k
    return dist


def _result_dist(entry: Mapping, camera: TsaiCamera) -> np.ndarray:
    d = entry.get("opencv_dist")
    if d is not None:
        arr = np.asarray(d, dtype=float).ravel()
        if arr.size in (4, 5, 8) and np.all(np.isfinite(arr)):
            return arr
    return camera.to_opencv()[1]


def tsai_from_opencv(
    K: np.ndarray,
    dist: Sequence[float],
    image_size_wh: tuple[int, int],
    R_cam_world: ArrayLike,
    t_cam_world_m: ArrayLike,
    *,
    pixel_size_mm: tuple[float, float] | None = None,
    n_samples: int = FIT_SAMPLES,
) -> tuple[TsaiCamera, float]:
    """The Tsai camera closest to an OpenCV (or COLMAP) camera.

    K maps exactly (``f = fy dy``, ``dx' = f / fx``, sx = 1, (Cx, Cy) = (K[0, 2], K[1, 2]) in our
    pixel convention). kappa1 is the least-squares fit of Tsai's ``X_u = X_d (1 + kappa1 r_d^2)``
    to OpenCV's distortion sampled over the image; tangential terms cannot be represented.

    Args:
        K: (3, 3) intrinsics in our pixel convention (no skew).
        dist: OpenCV coefficients (4, 5 or 8 values; empty = none).
        image_size_wh: (W, H) px.
        R_cam_world, t_cam_world_m: world -> camera (OpenCV frame), metres.
        pixel_size_mm: (dx', dy) mm; None: :data:`ASSUMED_PIXEL_SIZE_MM` (dy; dx' follows from fx / fy).

    Returns:
        (camera, max_px): the Tsai camera and the largest image distance between the two models.

    Raises:
        ValueError: K has skew or non-positive focal lengths.
    """
    K = np.asarray(K, dtype=float).reshape(3, 3)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    if not (fx > 0 and fy > 0) or not np.all(np.isfinite(K)):
        raise ValueError(f"K must have positive finite focal lengths, got fx={fx}, fy={fy}")
    if abs(K[0, 1]) > 1e-9 * fx or np.any(np.abs(K[2] - [0, 0, 1]) > 1e-12) or abs(K[1, 0]) > 1e-12:
        raise ValueError(
            "K has skew or is not of the form [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]: Tsai's model has no skew"
        )
    dy = float(pixel_size_mm[1]) if pixel_size_mm is not None else ASSUMED_PIXEL_SIZE_MM[1]
    f_mm = fy * dy
    dx = f_mm / fx
    R = orthonormalize(np.asarray(R_cam_world, dtype=float).reshape(3, 3))
    cam = TsaiCamera(
        f_mm=f_mm,
        kappa1_per_mm2=0.0,
        principal_point_px=(cx, cy),
        sx=1.0,
        pixel_size_mm=(dx, dy),
        image_size_wh=(int(image_size_wh[0]), int(image_size_wh[1])),
        R_cam_world=R,
        t_cam_world_m=t_cam_world_m,
    )
    dv = np.asarray(dist, dtype=float).ravel()
    if dv.size == 0 or not np.any(dv):
        return cam, 0.0
    # Sample undistorted normalised rays whose OpenCV image lies in the image; fit kappa1 on the sensor.
    corners = (_image_samples_px(cam.image_size_wh, 5) - [cx, cy]) / [fx, fy]
    reach = float(np.max(np.abs(corners)))
    g = np.linspace(-1.5 * reach, 1.5 * reach, 3 * n_samples)
    xu = np.column_stack([a.ravel() for a in np.meshgrid(g, g)])
    xd = opencv_distort_normalized(xu, dv)
    uv = xd * [fx, fy] + [cx, cy]
    w, h = cam.image_size_wh
    inside = (uv[:, 0] >= -0.5) & (uv[:, 0] <= w - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] <= h - 0.5)
    xu, xd = xu[inside], xd[inside]
    Xu, Xd = xu * f_mm, xd * f_mm  # sensor mm (normalised * f)
    rd2 = np.sum(Xd**2, axis=1)
    A = (Xd * rd2[:, None]).ravel()
    b = (Xu - Xd).ravel()
    kappa1 = float(A @ b / (A @ A)) if A @ A > 0 else 0.0
    cam = cam.replace(kappa1_per_mm2=kappa1)
    # Error of the conversion in the image: project the sampled rays through both models.
    xy_d_tsai = cam.distort_sensor(Xu) / f_mm
    e = (xy_d_tsai - xd) * [fx, fy]
    return cam, float(np.nanmax(np.hypot(e[:, 0], e[:, 1]))) if len(e) else 0.0


def _imported_entry(
    name: str,
    cam: TsaiCamera,
    *,
    source: str,
    fit_max_px: float,
    pixel_size_assumed: bool,
    dist: Sequence[float] | None = None,
) -> dict:
    d: dict[str, Any] = {"name": name, "status": "ok", "error": None}
    d.update(cam.to_dict())
    d["opencv_dist"] = (
        np.asarray(dist, dtype=float).ravel().tolist() if dist is not None else cam.to_opencv()[1].tolist()
    )
    d.update({"source": source, "fit_max_px": float(fit_max_px), "pixel_size_assumed": bool(pixel_size_assumed)})
    return d


def imported_result(cameras: Sequence[Mapping]) -> dict:
    """A ``domino-result/1`` dict holding imported cameras (e.g. for the Blender result import).

    Adds ``blender_matrix_world`` to every camera; residual fields (``rms_px`` ...) are null.
    """
    cams = []
    for c in cameras:
        cam = TsaiCamera.from_dict(c)
        d = dict(c)
        d.setdefault("rms_px", None)
        d.setdefault("max_px", None)
        d.setdefault("n_points", 0)
        d.setdefault("std", {})
        d["blender_matrix_world"] = blender_matrix_world_from_cv(cam.R_cam_world, cam.t_cam_world_m).tolist()
        cams.append(d)
    return {
        "format": RESULT_FORMAT,
        "cameras": cams,
        "placements": [],
        "summary": {"cameras_ok": len(cams), "cameras_failed": 0, "rms_px": None, "time_s": 0.0, "solver": "imported"},
    }


# ----------------------------------------------------------------------------- OpenCV YAML
def _cv2():
    import cv2

    return cv2


def export_opencv_yaml(result: Mapping | str | Path, path: PathLike) -> Path:
    """Write the calibrated cameras as an OpenCV ``FileStorage`` YAML file (atomically).

    Layout (see the module docstring for conventions)::

        format: "domino-opencv/1"
        pixel_convention: "(0,0) = centre of the top-left pixel (OpenCV's)"
        cameras:
           - name, image_size [W, H], K (3x3), dist (1x5), R (3x3), rvec (3x1), t (3x1, m),
             position_m (3x1), dist_fit_max_px, tsai_f_mm, tsai_kappa1_per_mm2,
             tsai_principal_point_px [Cx, Cy], tsai_sx, tsai_pixel_size_mm [dx', dy],
             rms_px (when known)
        failed_cameras: [{name, error}]

    Read it back with ``cv2.FileStorage(path, cv2.FILE_STORAGE_READ)`` (``fs.getNode("cameras")
    .at(i).getNode("K").mat()``) or :func:`import_opencv_yaml`.

    Args:
        result: a ``domino-result/1`` dict or the path of result.json.
        path: the .yaml file to write (parent folders are created).

    Returns:
        The path written.

    Raises:
        InputError: the result is malformed or has no calibrated camera.
    """
    cv2 = _cv2()
    data, shown = _as_result(result)
    cams = result_cameras(data)
    _need_cameras(cams, data, shown)
    entries = {c.get("name"): c for c in data["cameras"] if isinstance(c, Mapping) and c.get("status") == "ok"}
    fs = cv2.FileStorage(".yaml", cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
    fs.write("format", OPENCV_YAML_FORMAT)
    fs.writeComment(
        " Domino Grid cameras. World: metres, floor z = 0, +Z up. Camera frame: OpenCV "
        "(x right, y down, z forward); p_cam = R p_world + t. Pixels: (0,0) = centre of the "
        "top-left pixel (cv2.projectPoints' convention). dist = k1 k2 p1 p2 k3, the best fit of "
        "Tsai's radial model (exact Tsai in the tsai_* nodes)."
    )
    fs.write("pixel_convention", "(0,0) = centre of the top-left pixel")
    fs.startWriteStruct("cameras", cv2.FileNode_SEQ)
    for name, cam in cams.items():
        entry = entries[name]
        dist = _result_dist(entry, cam)
        dist5 = np.zeros(5)
        dist5[: min(5, dist.size)] = dist[:5]
        fs.startWriteStruct("", cv2.FileNode_MAP)
        fs.write("name", name)
        _write_seq(fs, "image_size", [int(v) for v in cam.image_size_wh])
        fs.write("K", cam.K_px)
        fs.write("dist", dist5.reshape(1, 5))
        fs.write("R", np.array(cam.R_cam_world))
        fs.write("rvec", matrix_to_rotvec(cam.R_cam_world).reshape(3, 1))
        fs.write("t", np.array(cam.t_cam_world_m).reshape(3, 1))
        fs.write("position_m", cam.position_m.reshape(3, 1))
        fs.write("dist_fit_max_px", opencv_fit_error_px(cam, dist5)[1])
        fs.write("tsai_f_mm", cam.f_mm)
        fs.write("tsai_kappa1_per_mm2", cam.kappa1_per_mm2)
        if cam.kappa2_per_mm4 != 0.0:
            fs.write("tsai_kappa2_per_mm4", cam.kappa2_per_mm4)
        _write_seq(fs, "tsai_principal_point_px", list(cam.principal_point_px))
        fs.write("tsai_sx", cam.sx)
        _write_seq(fs, "tsai_pixel_size_mm", list(cam.pixel_size_mm))
        rms = entry.get("rms_px")
        if isinstance(rms, (int, float)) and math.isfinite(rms):
            fs.write("rms_px", float(rms))
        fs.endWriteStruct()
    fs.endWriteStruct()
    failed = _failed_cameras(data)
    if failed:
        fs.startWriteStruct("failed_cameras", cv2.FileNode_SEQ)
        for name, err in failed:
            fs.startWriteStruct("", cv2.FileNode_MAP)
            fs.write("name", name)
            fs.write("error", err)
            fs.endWriteStruct()
        fs.endWriteStruct()
    return atomic_write_text(path, fs.releaseAndGetString())


def _write_seq(fs, key: str, values: Sequence) -> None:
    cv2 = _cv2()
    fs.startWriteStruct(key, cv2.FileNode_SEQ | cv2.FileNode_FLOW)
    for v in values:
        fs.write("", v)
    fs.endWriteStruct()


def _node_mat(node, shown: str, where: str, shape: tuple[int, ...], *, required: bool = True):
    if node.empty() or node.isNone():
        if required:
            raise InputError(f"is missing: give a {'x'.join(map(str, shape))} matrix", path=shown, field=where)
        return None
    m = node.mat() if node.isMap() else None
    if m is None and node.isSeq():
        m = np.array([node.at(k).real() for k in range(node.size())])
    if m is None:
        raise InputError(f"must be an opencv-matrix of shape {'x'.join(map(str, shape))}", path=shown, field=where)
    m = np.asarray(m, dtype=float)
    if m.size != int(np.prod(shape)) or not np.all(np.isfinite(m)):
        raise InputError(
            f"must hold {int(np.prod(shape))} finite numbers ({'x'.join(map(str, shape))}), got shape {m.shape}",
            path=shown,
            field=where,
        )
    return m.reshape(shape)


def _node_numbers(node, shown: str, where: str, n: int, *, required: bool = True):
    if node.empty() or node.isNone():
        if required:
            raise InputError(f"is missing: give [{', '.join(['...'] * n)}] ({n} numbers)", path=shown, field=where)
        return None
    if node.isSeq():
        vals = [node.at(k).real() for k in range(node.size())]
    elif node.isMap():
        vals = list(np.asarray(node.mat(), dtype=float).ravel())
    else:
        vals = [node.real()]
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise InputError(f"must be {n} finite numbers, got {vals!r}", path=shown, field=where)
    return tuple(float(v) for v in vals)


def _node_real(node, shown: str, where: str):
    if node.empty() or node.isNone():
        return None
    if not (node.isReal() or node.isInt()):
        raise InputError("must be a number", path=shown, field=where)
    return float(node.real())


def _agrees(a, b) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return bool(np.all(np.abs(a - b) <= _TSAI_AGREEMENT_REL * np.maximum(1.0, np.abs(b))))


def import_opencv_yaml(path: PathLike, *, pixel_size_mm: tuple[float, float] | None = None) -> list[dict]:
    """Read cameras from an OpenCV YAML/XML file written by :func:`export_opencv_yaml`.

    Cameras whose ``tsai_*`` nodes agree with their K are restored exactly (``source = "tsai"``);
    others (hand-written files, other tools using the same ``cameras`` layout with at least
    ``name``, ``image_size``, ``K``, ``R`` or ``rvec``, ``t``; ``dist`` optional) are converted with
    :func:`tsai_from_opencv` (``source = "opencv"``).

    Args:
        path: the .yaml / .yml / .xml file.
        pixel_size_mm: (dx', dy) for converted cameras (None: :data:`ASSUMED_PIXEL_SIZE_MM`).

    Returns:
        One TsaiCamera-like dict per camera (module docstring), in file order.

    Raises:
        InputError: missing or unreadable file, not OpenCV FileStorage, or a missing / bad node
            (named as ``cameras[i].K``).
    """
    cv2 = _cv2()
    p = Path(path)
    shown = str(path)
    if not p.is_file():
        raise InputError("file not found (check the path)", path=shown)
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError("not a UTF-8 text file (expected OpenCV YAML)", path=shown) from None
    if not text.strip():
        raise InputError("is empty (expected OpenCV YAML with a 'cameras' list)", path=shown)
    try:
        fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY | cv2.FILE_STORAGE_FORMAT_AUTO)
        opened = fs.isOpened()
    except (cv2.error, SystemError) as exc:
        msg = str(exc.__cause__ or exc).strip().splitlines()[-1] if str(exc.__cause__ or exc).strip() else "parse error"
        raise InputError(
            f"not a valid OpenCV YAML/XML file ({msg[:160]}): export it again with export_opencv_yaml", path=shown
        ) from None
    if not opened:
        raise InputError(
            "not an OpenCV YAML/XML file (it must start with '%YAML:1.0' or '%YAML 1.2' or <?xml>)", path=shown
        )
    try:
        root = fs.getNode("cameras")
        if root.empty() or root.isNone() or not root.isSeq():
            raise InputError(
                "is missing or not a list: expected a 'cameras' sequence of camera maps (see export_opencv_yaml)",
                path=shown,
                field="cameras",
            )
        out = []
        seen: set[str] = set()
        for i in range(root.size()):
            node = root.at(i)
            where = f"cameras[{i}]"
            if not node.isMap():
                raise InputError("must be a map of camera nodes", path=shown, field=where)
            nm = node.getNode("name")
            name = nm.string() if nm.isString() else ""
            if not name:
                raise InputError("is missing: every camera needs a name", path=shown, field=f"{where}.name")
            if name in seen:
                raise InputError(
                    f"{name!r} is used twice: camera names must be unique", path=shown, field=f"{where}.name"
                )
            seen.add(name)
            size = _node_numbers(node.getNode("image_size"), shown, f"{where}.image_size", 2)
            if any(v <= 0 or not float(v).is_integer() for v in size):
                raise InputError(
                    f"must be whole positive pixel counts [W, H], got {list(size)}",
                    path=shown,
                    field=f"{where}.image_size",
                )
            size_wh = (int(size[0]), int(size[1]))
            K = _node_mat(node.getNode("K"), shown, f"{where}.K", (3, 3))
            dist_node = node.getNode("dist")
            dist = np.zeros(5)
            if not (dist_node.empty() or dist_node.isNone()):
                m = dist_node.mat() if dist_node.isMap() else None
                dv = np.asarray(
                    m if m is not None else [dist_node.at(k).real() for k in range(dist_node.size())], dtype=float
                ).ravel()
                if dv.size not in (4, 5, 8) or not np.all(np.isfinite(dv)):
                    raise InputError(
                        f"must hold 4, 5 or 8 finite OpenCV coefficients, got {dv.size}",
                        path=shown,
                        field=f"{where}.dist",
                    )
                dist = dv
            R = _node_mat(node.getNode("R"), shown, f"{where}.R", (3, 3), required=False)
            if R is None:
                rvec = _node_mat(node.getNode("rvec"), shown, f"{where}.R", (3, 1))
                R = cv2.Rodrigues(rvec.reshape(3, 1))[0]
            if abs(np.linalg.det(R) - 1.0) > 1e-6 or np.max(np.abs(R @ R.T - np.eye(3))) > 1e-6:
                raise InputError("is not a rotation matrix (R R^T = I, det R = 1)", path=shown, field=f"{where}.R")
            t = _node_mat(node.getNode("t"), shown, f"{where}.t", (3,))
            out.append(_yaml_camera(node, shown, where, name, size_wh, K, dist, R, t, pixel_size_mm))
    finally:
        fs.release()
    return out


def _yaml_camera(node, shown, where, name, size_wh, K, dist, R, t, pixel_size_mm) -> dict:
    f_mm = _node_real(node.getNode("tsai_f_mm"), shown, f"{where}.tsai_f_mm")
    if f_mm is not None:
        k1 = _node_real(node.getNode("tsai_kappa1_per_mm2"), shown, f"{where}.tsai_kappa1_per_mm2") or 0.0
        k2 = _node_real(node.getNode("tsai_kappa2_per_mm4"), shown, f"{where}.tsai_kappa2_per_mm4") or 0.0
        pp = _node_numbers(node.getNode("tsai_principal_point_px"), shown, f"{where}.tsai_principal_point_px", 2)
        sx = _node_real(node.getNode("tsai_sx"), shown, f"{where}.tsai_sx") or 1.0
        pix = _node_numbers(node.getNode("tsai_pixel_size_mm"), shown, f"{where}.tsai_pixel_size_mm", 2)
        try:
            cam = TsaiCamera(
                f_mm=f_mm,
                kappa1_per_mm2=k1,
                principal_point_px=pp,
                sx=sx,
                pixel_size_mm=pix,
                image_size_wh=size_wh,
                R_cam_world=R,
                t_cam_world_m=t,
                kappa2_per_mm4=k2,
            )
        except ValueError as exc:
            raise InputError(f"tsai_* nodes do not make a camera: {exc}", path=shown, field=where) from None
        if _agrees(cam.K_px, K):
            return _imported_entry(name, cam, source="tsai", fit_max_px=0.0, pixel_size_assumed=False, dist=dist)
        pixel_size_mm = pixel_size_mm or pix
    try:
        cam, err = tsai_from_opencv(K, dist, size_wh, R, t, pixel_size_mm=pixel_size_mm)
    except ValueError as exc:
        raise InputError(str(exc), path=shown, field=f"{where}.K") from None
    return _imported_entry(
        name, cam, source="opencv", fit_max_px=err, pixel_size_assumed=pixel_size_mm is None, dist=dist
    )


# ----------------------------------------------------------------------------- COLMAP text
def colmap_image_name(name: str) -> str:
    """A camera name as a COLMAP image NAME (white space -> ``_``)."""
    return re.sub(r"\s", "_", name)


def _g(v: float) -> str:
    return repr(float(v))


def export_colmap_text(result: Mapping | str | Path, out_dir: PathLike, *, model: str = "OPENCV") -> dict[str, Path]:
    """Write the calibrated cameras as a COLMAP text model (cameras.txt, images.txt, points3D.txt).

    Conventions (module docstring): ``cx_colmap = Cx + 0.5``, ``cy_colmap = Cy + 0.5``;
    (QW, QX, QY, QZ, TX, TY, TZ) = cam_from_world = (R_cam_world, t_cam_world_m in metres).

    Args:
        result: a ``domino-result/1`` dict or the path of result.json.
        out_dir: folder to write into (created; the three files are replaced atomically).
        model: ``"OPENCV"`` (default: k1, k2 fitted to Tsai's distortion in pixels, p1 = p2 = 0),
            ``"FULL_OPENCV"`` (k1, k2, k3 fitted; k4..k6 = 0) or ``"PINHOLE"`` (only for cameras
            with kappa1 = 0).

    Returns:
        {"cameras": path, "images": path, "points3D": path}.

    Raises:
        InputError: bad result, no calibrated camera, unknown model, or PINHOLE with distortion.
    """
    if model not in ("OPENCV", "FULL_OPENCV", "PINHOLE"):
        raise InputError(f"COLMAP model {model!r} is not supported for export; use OPENCV, FULL_OPENCV or PINHOLE")
    data, shown = _as_result(result)
    cams = result_cameras(data)
    _need_cameras(cams, data, shown)
    cam_lines = [
        "# Camera list with one line of data per camera:",
        "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]",
        f"# Number of cameras: {len(cams)}",
        "# Written by Domino Grid. Principal point in COLMAP's convention ((0,0) = top-left corner "
        "of the image) = Domino's + 0.5 px.",
        "# Distortion: the pixel least-squares fit of Tsai's radial model; the exact Tsai camera is in "
        "the '# domino-tsai' line before each camera.",
    ]
    img_lines = [
        "# Image list with two lines of data per image:",
        "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME",
        "#   POINTS2D[] as (X, Y, POINT3D_ID)",
        f"# Number of images: {len(cams)}, mean observations per image: 0",
    ]
    used_names: set[str] = set()
    for cid, (name, cam) in enumerate(cams.items(), start=1):
        fx, fy = cam.fx_px, cam.fy_px
        cx, cy = (v + COLMAP_PIXEL_OFFSET_PX for v in cam.principal_point_px)
        if model == "PINHOLE":
            if cam.is_distorted:
                raise InputError(
                    f"camera {name!r} has kappa1 = {cam.kappa1_per_mm2:g} mm^-2: PINHOLE would drop "
                    "its distortion; export with model OPENCV",
                    path=shown,
                )
            params = [fx, fy, cx, cy]
            dist = np.zeros(5)
        elif model == "OPENCV":
            dist = opencv_radial_fit(cam, 2)
            params = [fx, fy, cx, cy, dist[0], dist[1], 0.0, 0.0]
        else:
            dist = opencv_radial_fit(cam, 3)
            params = [fx, fy, cx, cy, dist[0], dist[1], 0.0, 0.0, dist[4], 0.0, 0.0, 0.0]
        fit_rms, fit_max = opencv_fit_error_px(cam, dist)
        tsai = {
            "camera_id": cid,
            "name": name,
            "f_mm": cam.f_mm,
            "kappa1_per_mm2": cam.kappa1_per_mm2,
            "principal_point_px": list(cam.principal_point_px),
            "sx": cam.sx,
            "pixel_size_mm": list(cam.pixel_size_mm),
            "fit_max_px": fit_max,
        }
        if cam.kappa2_per_mm4 != 0.0:
            tsai["kappa2_per_mm4"] = cam.kappa2_per_mm4
        cam_lines.append("# domino-tsai " + json.dumps(tsai))
        w, h = cam.image_size_wh
        cam_lines.append(" ".join([str(cid), model, str(w), str(h)] + [_g(v) for v in params]))
        image_name = colmap_image_name(name)
        if image_name in used_names:
            raise InputError(
                f"cameras {name!r} and another one give the same COLMAP image name {image_name!r} "
                "(white space becomes '_'): rename one",
                path=shown,
            )
        used_names.add(image_name)
        q = rotation_to_quaternion(cam.R_cam_world)
        img_lines.append(
            " ".join([str(cid)] + [_g(v) for v in q] + [_g(v) for v in cam.t_cam_world_m] + [str(cid), image_name])
        )
        img_lines.append("")
    pts_lines = [
        "# 3D point list with one line of data per point:",
        "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)",
        "# Number of points: 0, mean track length: 0",
    ]
    out = Path(out_dir)
    return {
        "cameras": atomic_write_text(out / "cameras.txt", "\n".join(cam_lines) + "\n"),
        "images": atomic_write_text(out / "images.txt", "\n".join(img_lines) + "\n"),
        "points3D": atomic_write_text(out / "points3D.txt", "\n".join(pts_lines) + "\n"),
    }


def _read_text(path: Path) -> list[str]:
    if not path.is_file():
        raise InputError("file not found (a COLMAP text model has cameras.txt and images.txt)", path=str(path))
    try:
        return path.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError:
        raise InputError(
            "not a UTF-8 text file (is this the binary model? export it as text: "
            "colmap model_converter --output_type TXT)",
            path=str(path),
        ) from None


def _numbers(items: Sequence[str], path: Path, line_no: int, what: str) -> list[float]:
    try:
        vals = [float(x) for x in items]
    except ValueError:
        raise InputError(f"line {line_no}: {what} must be numbers, got {' '.join(items)!r}", path=str(path)) from None
    if not all(math.isfinite(v) for v in vals):
        raise InputError(f"line {line_no}: {what} must be finite numbers", path=str(path))
    return vals


def _colmap_intrinsics(model: str, params: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """(K in OUR pixel convention, OpenCV dist) of a COLMAP camera."""
    p = dict(zip(COLMAP_MODELS[model], params))
    fx = p.get("fx", p.get("f"))
    fy = p.get("fy", p.get("f"))
    cx, cy = p["cx"] - COLMAP_PIXEL_OFFSET_PX, p["cy"] - COLMAP_PIXEL_OFFSET_PX
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    if model == "FULL_OPENCV":
        dist = np.array([p[k] for k in ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")])
    else:
        dist = np.array([p.get("k1", 0.0), p.get("k2", 0.0), p.get("p1", 0.0), p.get("p2", 0.0), 0.0])
    return K, dist


def import_colmap_text(model_dir: PathLike, *, pixel_size_mm: tuple[float, float] | None = None) -> list[dict]:
    """Read the cameras of a COLMAP text model (cameras.txt + images.txt; points3D.txt is not needed).

    Every image becomes one camera named by its NAME. Intrinsics come from the exact
    ``# domino-tsai`` comment when it still agrees with the camera line (``source = "tsai"``),
    else they are converted (``source = "opencv"``, :func:`tsai_from_opencv`). Supported models:
    SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV, FULL_OPENCV.

    Args:
        model_dir: the folder holding cameras.txt and images.txt.
        pixel_size_mm: (dx', dy) for converted cameras (None: :data:`ASSUMED_PIXEL_SIZE_MM`).

    Returns:
        One TsaiCamera-like dict per image (module docstring), in file order.

    Raises:
        InputError: a missing file, a malformed line (file and line number named), an unknown
            camera model or an image naming an unknown CAMERA_ID.
    """
    d = Path(model_dir)
    if not d.is_dir():
        raise InputError("is not a folder (give the folder holding cameras.txt and images.txt)", path=str(d))
    cpath, ipath = d / "cameras.txt", d / "images.txt"
    intr: dict[int, tuple[str, tuple[int, int], list[float], int]] = {}
    tsai_notes: dict[int, dict] = {}
    for n, raw in enumerate(_read_text(cpath), start=1):
        line = raw.strip()
        if line.startswith("# domino-tsai "):
            try:
                note = json.loads(line[len("# domino-tsai ") :])
                tsai_notes[int(note["camera_id"])] = note
            except (ValueError, KeyError, TypeError):
                pass  # a damaged note only loses exactness
            continue
        if not line or line.startswith("#"):
            continue
        items = line.split()
        if len(items) < 4:
            raise InputError(
                f"line {n}: expected 'CAMERA_ID MODEL WIDTH HEIGHT PARAMS...', got {line!r}", path=str(cpath)
            )
        model = items[1]
        if model not in COLMAP_MODELS:
            raise InputError(
                f"line {n}: camera model {model!r} is not supported; use one of {', '.join(COLMAP_MODELS)}",
                path=str(cpath),
            )
        vals = _numbers([items[0], items[2], items[3]], cpath, n, "CAMERA_ID, WIDTH, HEIGHT")
        if not all(float(v).is_integer() and v > 0 for v in vals):
            raise InputError(f"line {n}: CAMERA_ID, WIDTH and HEIGHT must be positive whole numbers", path=str(cpath))
        params = _numbers(items[4:], cpath, n, "PARAMS")
        if len(params) != len(COLMAP_MODELS[model]):
            raise InputError(
                f"line {n}: model {model} has {len(COLMAP_MODELS[model])} parameters "
                f"({', '.join(COLMAP_MODELS[model])}), got {len(params)}",
                path=str(cpath),
            )
        cid = int(vals[0])
        if cid in intr:
            raise InputError(f"line {n}: CAMERA_ID {cid} is listed twice", path=str(cpath))
        intr[cid] = (model, (int(vals[1]), int(vals[2])), params, n)
    lines = _read_text(ipath)
    out: list[dict] = []
    seen: set[str] = set()
    k = 0
    while k < len(lines):
        line = lines[k].strip()
        k += 1
        if not line or line.startswith("#"):
            continue
        n = k
        items = line.split()
        k += 1  # the POINTS2D line that follows (may be empty)
        if len(items) < 10:
            raise InputError(
                f"line {n}: expected 'IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME', got {line!r}", path=str(ipath)
            )
        vals = _numbers(items[1:9], ipath, n, "QW QX QY QZ TX TY TZ CAMERA_ID")
        cid = vals[7]
        if not float(cid).is_integer() or int(cid) not in intr:
            raise InputError(f"line {n}: CAMERA_ID {items[8]} is not in cameras.txt", path=str(ipath))
        name = " ".join(items[9:])
        if name in seen:
            raise InputError(f"line {n}: image NAME {name!r} is used twice", path=str(ipath))
        seen.add(name)
        try:
            R = quaternion_to_rotation(vals[0:4])
        except ValueError as exc:
            raise InputError(f"line {n}: {exc}", path=str(ipath)) from None
        t = np.array(vals[4:7])
        model, size_wh, params, cline = intr[int(cid)]
        K, dist = _colmap_intrinsics(model, params)
        out.append(_colmap_camera(name, tsai_notes.get(int(cid)), size_wh, K, dist, R, t, pixel_size_mm, cpath, cline))
    return out


def _colmap_camera(name, note, size_wh, K, dist, R, t, pixel_size_mm, cpath, cline) -> dict:
    if note is not None:
        try:
            cam = TsaiCamera(
                f_mm=note["f_mm"],
                kappa1_per_mm2=note["kappa1_per_mm2"],
                kappa2_per_mm4=note.get("kappa2_per_mm4") or 0.0,
                principal_point_px=note["principal_point_px"],
                sx=note["sx"],
                pixel_size_mm=note["pixel_size_mm"],
                image_size_wh=size_wh,
                R_cam_world=R,
                t_cam_world_m=t,
            )
        except (KeyError, TypeError, ValueError):
            cam = None
        note_name = note.get("name")
        if not isinstance(note_name, str) or colmap_image_name(note_name) != name:
            note_name = name  # the note belongs to another image of this camera
        if cam is not None and _agrees(cam.K_px, K):
            return _imported_entry(note_name, cam, source="tsai", fit_max_px=0.0, pixel_size_assumed=False, dist=dist)
        if cam is not None:
            pixel_size_mm = pixel_size_mm or cam.pixel_size_mm
    try:
        cam, err = tsai_from_opencv(K, dist, size_wh, R, t, pixel_size_mm=pixel_size_mm)
    except ValueError as exc:
        raise InputError(f"line {cline}: {exc}", path=str(cpath)) from None
    return _imported_entry(
        name, cam, source="opencv", fit_max_px=err, pixel_size_assumed=pixel_size_mm is None, dist=dist
    )
