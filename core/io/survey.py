"""Read and write the survey and result formats (docs/file_format.md).

Every reader validates the whole structure and raises one :class:`InputError` naming the
file, the field (a JSON path such as ``cameras[3].grid.rows``) and what to change. Every
writer is atomic: a temporary file in the destination folder, then ``os.replace``.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InputError
from ..geometry.camera_model import LENS_MODELS
from ..target import DOT_SHAPES, TILE_KINDS, DominoTarget, GridSpec, Placement
from .limits import MAX_CAMERA_SIDE_PX, MAX_GRID_DOTS, MAX_GRID_SIDE, SIGMA_PX_MAX, SIGMA_PX_MIN
from .reader import Fields, read_json_file

if TYPE_CHECKING:
    from ..geometry.camera_model import TsaiCamera
    from ..hints import PathLike

SURVEY_FORMAT = "domino-survey/1"
RESULT_FORMAT = "domino-result/1"
GRID_FORMAT = "domino-grid/1"
#: The pixel size (mm) of a photo whose survey entry gives no ``pixel_size_mm``: the solve then works
#: in pixel units (docs/file_format.md, "Unknown pixel size"): f_mm / 0.005 is f in px, and
#: kappa1_per_mm2 / kappa2_per_mm4 are per (0.005 mm)^2 / ^4 of this nominal sensor.
NOMINAL_PIXEL_SIZE_MM = (0.005, 0.005)


# ----------------------------------------------------------------------------- atomic output
def atomic_write_bytes(path: PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temp file in the same folder + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name[:40]}.", suffix=".tmp", dir=str(path.parent))
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual file mode
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError) and not exc.filename:  # a write on the descriptor names no file
            raise OSError(exc.errno, exc.strerror, str(path)) from None
        raise
    return path


def _umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask


def atomic_write_text(path: PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _nan_to_none(o):
    if isinstance(o, float):
        return None if not math.isfinite(o) else o
    if isinstance(o, dict):
        return {k: _nan_to_none(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_nan_to_none(v) for v in o]
    if isinstance(o, np.ndarray):
        return _nan_to_none(o.tolist())
    if isinstance(o, (np.floating,)):
        return _nan_to_none(float(o))
    return o


def write_json(path: PathLike, obj: Any, *, indent: int | None = 1) -> Path:
    """Write ``obj`` as JSON atomically. Non-finite floats become ``null`` (valid JSON)."""
    text = json.dumps(_nan_to_none(obj), indent=indent, default=_json_default)
    return atomic_write_text(path, text + "\n")


def read_json(path: PathLike, *, expected_format: str | None = None) -> dict:
    """Load a JSON object (:func:`core.io.reader.read_json_file`: UTF-8 only, depth bounded,
    duplicate keys refused); InputError naming the file for any problem or a wrong ``format``."""
    return read_json_file(path, expected_format=expected_format)


def read_target(f: Fields | None) -> DominoTarget:
    """The ``target`` object (paper defaults for what it leaves out)."""
    d = DominoTarget()
    if f is None:
        return d
    t = DominoTarget(
        tile_length_m=f.number("tile_length_m", default=d.tile_length_m, positive=True),
        tile_width_m=f.number("tile_width_m", default=d.tile_width_m, positive=True),
        dot_size_m=f.number("dot_size_m", default=d.dot_size_m, positive=True),
        dot_polarity=f.string("dot_polarity", default=d.dot_polarity, choices=("light", "dark", "auto")),
        dot_shape=f.string("dot_shape", default=d.dot_shape, choices=DOT_SHAPES),
    )
    if t.dot_size_m >= min(t.pitch_length_m, t.pitch_width_m):
        raise f.err(
            "dot_size_m",
            f"{t.dot_size_m} m is not smaller than the dot pitch "
            f"({min(t.pitch_length_m, t.pitch_width_m):.3f} m): dots would touch",
        )
    return t


def read_grid(f: Fields) -> GridSpec:
    """The ``grid`` object of a survey camera."""
    rows = f.integer("rows", required=True, minimum=2)
    cols = f.integer("cols", required=True, minimum=2)
    if max(rows, cols) > MAX_GRID_SIDE or rows * cols > MAX_GRID_DOTS:
        raise f.err(
            "rows" if rows >= cols else "cols",
            f"a {rows} x {cols} grid is far more dots than a photo shows (at most {MAX_GRID_SIDE} a side, "
            f"{MAX_GRID_DOTS} dots): check rows and cols",
        )
    origin = f.vector("origin_m", 2, required=True)
    rs = f.vector("row_step_m", 2, required=True)
    cs = f.vector("col_step_m", 2, required=True)
    if abs(rs[0] * cs[1] - rs[1] * cs[0]) < 1e-9 * max(1.0, np.hypot(*rs) * np.hypot(*cs)):
        raise f.err("col_step_m", "is parallel to row_step_m (or zero): the grid steps must span the floor")
    return GridSpec(rows, cols, origin, rs, cs)


# ----------------------------------------------------------------------------- survey
@dataclass(frozen=True, eq=False)
class SurveyPhoto:
    """One photo of the survey (docs/file_format.md ``cameras[i]``). Lengths in metres, pixels (0,0)-centred.

    Exactly one source of image points: ``image_path`` (the grid finder runs on it) or
    ``points_px`` (already measured, row-major over the grid, NaN rows for dots not seen).
    World points come from ``grid`` or from ``points_world_m`` (arbitrary correspondences).
    """

    name: str
    image_size_wh: tuple[int, int]
    pixel_size_mm: tuple[float, float]
    image_path: str | None = None
    image_rel: str | None = None
    points_px: np.ndarray | None = None
    points_world_m: np.ndarray | None = None
    grid: GridSpec | None = None
    #: (N,) each dot's own localisation std per axis, px, in the order of ``points_px`` (NaN for
    #: a dot not seen); None: every dot at the photo's noise (docs/file_format.md)
    points_sigma_px: np.ndarray | None = None
    focal_length_mm: float | None = None
    principal_point_px: tuple[float, float] | None = None
    fit_principal_point: bool = False
    principal_point_std_px: float | None = None
    kappa1_per_mm2: float | None = None
    step: int | None = None
    position_hint_m: tuple[float, float, float] | None = None
    position_hint_tolerance_m: float | None = None
    leftmost_dot_rc: tuple[int, int] | None = None
    camera_id: str | None = None
    dot_polarity: str | None = None
    look_at_m: tuple[float, float, float] | None = None
    roll_deg: float = 0.0
    fixed_pose: bool = False
    board_pose: str | None = None
    lens_model: str = "kappa1"
    pixel_units: bool = False
    fit_sx: bool | None = None

    def planned_camera(self) -> TsaiCamera | None:
        """The planned TsaiCamera (pose from ``position_hint_m``, ``look_at_m``, ``roll_deg``), or None."""
        if self.position_hint_m is None or self.look_at_m is None:
            return None
        from ..geometry.camera_model import TsaiCamera
        from ..geometry.transforms import look_at_cv

        R, t = look_at_cv(np.array(self.position_hint_m), np.array(self.look_at_m), self.roll_deg)
        return TsaiCamera.from_pinhole(
            f_mm=self.focal_length_mm or 6.0,
            pixel_size_mm=self.pixel_size_mm,
            image_size_wh=self.image_size_wh,
            R_cam_world=R,
            t_cam_world_m=t,
            principal_point_px=self.principal_point_px,
            kappa1_per_mm2=self.kappa1_per_mm2 or 0.0,
        )

    @property
    def physical_camera_id(self) -> str:
        """Photos with the same id share intrinsics in the joint solve (default: the photo name)."""
        return self.camera_id or self.name


@dataclass(frozen=True, eq=False)
class Survey:
    """A whole survey file: target, photos and (optionally) the physical tile placements."""

    target: DominoTarget
    photos: tuple[SurveyPhoto, ...]
    placements: tuple[Placement, ...] = ()
    path: str | None = None
    sigma_px: float | None = None
    extra: dict = field(default_factory=dict)

    @property
    def base_dir(self) -> Path:
        return Path(self.path).resolve().parent if self.path else Path.cwd()

    def photo(self, name: str) -> SurveyPhoto:
        """The photo called ``name`` (KeyError when none is)."""
        for photo in self.photos:
            if photo.name == name:
                return photo
        raise KeyError(name)

    @property
    def cameras(self) -> tuple[SurveyPhoto, ...]:
        """Deprecated alias of :attr:`photos` (the same tuple; read-only), kept for old scripts."""
        return self.photos

    def camera(self, name: str) -> SurveyPhoto:
        """Deprecated alias of :meth:`photo`, kept for old scripts."""
        return self.photo(name)


def _read_points_sigma(f: Fields, name: str, points_px: np.ndarray | None) -> np.ndarray | None:
    """``points_sigma_px``: one std per axis (px, >= 0, null for a dot not seen) per ``points_px`` entry."""
    if not f.has("points_sigma_px") or f.raw("points_sigma_px") is None:
        return None
    key = "points_sigma_px"
    v = f.raw(key)
    if points_px is None:
        raise f.err(key, f"photo {name!r}: points_sigma_px needs 'points_px' (the stds of the dots given there)")
    if not isinstance(v, list):
        raise f.err(key, f"photo {name!r}: must be a list of {len(points_px)} numbers (px, null for a dot not seen)")
    if len(v) != len(points_px):
        raise f.err(
            key,
            f"photo {name!r}: has {len(v)} entries for {len(points_px)} points_px: give one std per dot, in the "
            "order of points_px (null for a dot not seen)",
        )
    out = np.full(len(v), np.nan)
    for i, s in enumerate(v):
        if s is None:
            continue
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not np.isfinite(s):
            raise f.err(f"{key}[{i}]", f"photo {name!r}: must be a number of px (or null), got {s!r}")
        if s < 0:
            raise f.err(f"{key}[{i}]", f"photo {name!r}: is negative ({s}): a std is >= 0 px")
        out[i] = float(s)
    return out


def _read_photo(f: Fields, base_dir: Path, check_files: bool, require_photos: bool = True) -> SurveyPhoto:
    name = f.string("name", required=True)
    size = f.vector("image_size_px", 2, required=True, positive=True, integer=True, hint="[width, height] in pixels")
    if max(size) > MAX_CAMERA_SIDE_PX:
        raise f.err("image_size_px", f"{list(size)} px is larger than any camera (at most {MAX_CAMERA_SIDE_PX} a side)")
    pix = f.vector("pixel_size_mm", 2, positive=True, hint="[dx, dy] in mm (e.g. [0.0074, 0.0074])")
    pixel_units = pix is None
    if pix is None:
        pix = NOMINAL_PIXEL_SIZE_MM
    elif max(pix) > 1.0:
        raise f.err("pixel_size_mm", f"{list(pix)} looks like micrometres: give millimetres (e.g. 0.0074)")
    image_rel = f.string("image")
    points_px = f.points("points_px", 2, allow_null=True)
    if image_rel is not None and points_px is not None:
        raise f.err(None, "give exactly one of 'image' (a photo) or 'points_px' (measured dots), not both")
    if require_photos and image_rel is None and points_px is None:
        raise f.err(None, "give exactly one of 'image' (a photo) or 'points_px' (measured dots)")
    image_path = None
    if image_rel is not None:
        if "\x00" in image_rel:
            raise f.err("image", "contains a NUL character: give the photo's file name")
        p = Path(image_rel)
        image_path = str(p if p.is_absolute() else (base_dir / p))
        if check_files and not Path(image_path).is_file():
            raise f.err("image", f"photo {image_rel!r} not found (paths are relative to the survey file)")
    points_world = f.points("points_world_m", 3)
    grid_f = f.obj("grid", "survey.grid")
    grid = read_grid(grid_f) if grid_f is not None else None
    if grid is None and points_world is None:
        raise f.err("grid", "is missing: give the grid the photo shows (or 'points_world_m')")
    if grid is not None and points_world is not None:
        raise f.err("points_world_m", "give either 'grid' or 'points_world_m', not both")
    if points_px is not None:
        n_world = grid.n_points if grid is not None else len(points_world)  # type: ignore[arg-type]  # one of the two is set (checked above)
        if len(points_px) != n_world:
            raise f.err(
                "points_px",
                f"has {len(points_px)} points but the "
                f"{'grid has ' + str(grid.rows) + 'x' + str(grid.cols) if grid else 'world list has'}"
                f" {n_world}: one point per dot, row-major, null for a dot not seen",
            )
    if points_world is not None and image_rel is not None:
        raise f.err("points_world_m", "arbitrary world points need measured 'points_px', not an image")
    points_sigma = _read_points_sigma(f, name, points_px)
    focal = f.number("focal_length_mm", positive=True)
    if focal is not None and pixel_units:
        raise f.err(
            "focal_length_mm",
            "needs the camera's pixel_size_mm (a focal length in mm means nothing in pixel units): give "
            "pixel_size_mm, or leave focal_length_mm out",
        )
    pp = f.vector("principal_point_px", 2)
    if pp is not None and not (-0.5 <= pp[0] <= size[0] - 0.5 and -0.5 <= pp[1] <= size[1] - 0.5):
        raise f.err(
            "principal_point_px",
            f"{list(pp)} lies outside the {int(size[0])}x{int(size[1])} image: give it in this image's pixels "
            "(or leave it out: the image centre)",
        )
    step = f.integer("step", minimum=0)
    hint = f.vector("position_hint_m", 3)
    hint_tol = f.number("position_hint_tolerance_m", positive=True)
    left = f.vector("leftmost_dot", 2)
    if left is not None:
        if (
            grid is None
            or not all(float(x).is_integer() for x in left)
            or not (0 <= left[0] < grid.rows and 0 <= left[1] < grid.cols)
        ):
            raise f.err("leftmost_dot", f"must be a grid index [r, c] inside the grid, got {list(left)}")
        left = (int(left[0]), int(left[1]))
    camera_id = f.string("camera_id")
    fixed_pose = f.boolean("fixed_pose")
    if fixed_pose and camera_id is None:
        raise f.err("fixed_pose", "needs a camera_id: the photos of one fixed camera share its camera_id")
    board_pose = f.string("board_pose")
    if board_pose is not None and step is not None:
        raise f.err(
            "board_pose",
            "a photo of a hand-held board has no leapfrog step (its grid is on the board, not on the floor): "
            "remove 'step' or 'board_pose'",
        )
    if board_pose is not None and points_world is not None:
        raise f.err(
            "board_pose", "a hand-held board's photo needs its 'grid' (in the board's frame), not points_world_m"
        )
    return SurveyPhoto(
        name=name,
        image_size_wh=(int(size[0]), int(size[1])),
        pixel_size_mm=pix,
        image_path=image_path,
        image_rel=image_rel,
        points_px=points_px,
        points_world_m=points_world,
        grid=grid,
        points_sigma_px=points_sigma,
        focal_length_mm=focal,
        principal_point_px=pp,
        fit_principal_point=f.boolean("fit_principal_point"),
        principal_point_std_px=f.number("principal_point_std_px", nonneg=True),
        kappa1_per_mm2=f.number("kappa1_per_mm2"),
        step=step,
        position_hint_m=hint,
        position_hint_tolerance_m=hint_tol,
        leftmost_dot_rc=left,
        camera_id=camera_id,
        dot_polarity=f.string("dot_polarity", choices=("light", "dark", "auto")),
        look_at_m=f.vector("look_at_m", 3),
        roll_deg=f.number("roll_deg", default=0.0),
        fixed_pose=fixed_pose,
        board_pose=board_pose,
        lens_model=f.string("lens_model", default="kappa1", choices=LENS_MODELS),
        pixel_units=pixel_units,
        fit_sx=f.boolean("fit_sx") if f.has("fit_sx") else None,
    )


def _check_camera_ids(root: Fields, photos: list[SurveyPhoto]) -> None:
    """Every photo of one ``camera_id`` has the same image size, ``fixed_pose``, ``lens_model``,
    ``fit_sx`` and pixel size (given or not): one physical camera (docs/file_format.md, "One camera,
    many photos")."""
    first: dict[str, int] = {}
    for i, c in enumerate(photos):
        if c.camera_id is None:
            continue
        j = first.setdefault(c.camera_id, i)
        if j == i:
            continue
        a = photos[j]
        for fld, va, vb in (
            ("image_size_px", list(a.image_size_wh), list(c.image_size_wh)),
            ("fixed_pose", a.fixed_pose, c.fixed_pose),
            ("lens_model", a.lens_model, c.lens_model),
            ("fit_sx", a.fit_sx, c.fit_sx),
            (
                "pixel_size_mm",
                None if a.pixel_units else list(a.pixel_size_mm),
                None if c.pixel_units else list(c.pixel_size_mm),
            ),
        ):
            if va != vb:
                raise root.err(
                    f"cameras[{i}].{fld}",
                    f"is {vb if vb is not None else 'not given'} but {a.name!r} (cameras[{j}]) of the same camera_id "
                    f"{c.camera_id!r} has {va if va is not None else 'none'}: the photos of one camera_id are one "
                    "physical camera (same image size, fixed_pose, lens_model, fit_sx and pixel_size_mm); fix it or "
                    "give this photo its own camera_id",
                )


def _check_fit_sx(root: Fields, photos: list[SurveyPhoto]) -> None:
    """``fit_sx`` needs the camera's views of the target from two or more poses: several photos of
    one ``camera_id`` that moves, or a fixed camera (``fixed_pose``) seeing a hand-held board in two
    or more ``board_pose`` ids. One view of a plane leaves the aspect tied to the tilt
    (docs/conventions.md, "Square pixels")."""
    for i, c in enumerate(photos):
        if not c.fit_sx:
            continue
        mates = [p for p in photos if c.camera_id is not None and p.camera_id == c.camera_id]
        if c.fixed_pose:
            boards = {p.board_pose for p in mates if p.board_pose is not None}
            if len(boards) < 2:
                raise root.err(
                    f"cameras[{i}].fit_sx",
                    f"is true but camera {c.physical_camera_id!r} is fixed (fixed_pose) and sees the target from one pose "
                    f"only ({len(boards)} board_pose id(s)): its pixel aspect cannot be told from a tilt; photograph "
                    "a hand-held board in two or more poses (board_pose), or remove fit_sx",
                )
        elif len(mates) < 2:
            raise root.err(
                f"cameras[{i}].fit_sx",
                f"is true but {c.name!r} is the only photo of its camera"
                + ("" if c.camera_id is not None else " (no camera_id)")
                + ": one view of a plane cannot tell the pixel aspect from a tilt; give two or more photos of the "
                "camera from different poses one camera_id, or remove fit_sx",
            )


def _read_placement(f: Fields) -> Placement:
    surveyed = f.boolean("surveyed")
    check_only = f.boolean("check_only")
    if check_only and not surveyed:
        raise f.err(
            "check_only", "a check tile must be measured: set 'surveyed': true and its measured corner_m / yaw_deg"
        )
    return Placement(
        id=f.string("id", required=True),
        kind=f.string("kind", default="dotted", choices=TILE_KINDS),
        corner_m=f.vector("corner_m", 2, required=True),
        yaw_deg=f.number("yaw_deg", default=0.0),
        steps=f.int_list("steps", nonneg=True),
        adjoins=f.text_list("adjoins", allow_single=True),
        surveyed=surveyed,
        sigma_m=f.number("sigma_m", positive=True),
        sigma_yaw_deg=f.number("sigma_yaw_deg", positive=True),
        check_only=check_only,
    )


def parse_survey(
    data: dict, *, path: str | None = None, check_files: bool = True, require_photos: bool = True
) -> Survey:
    """Validate a survey dict (docs/file_format.md) into a :class:`Survey`.

    ``require_photos=False`` accepts planned cameras with neither ``image`` nor ``points_px``
    (the plan's survey skeleton, for ``predict``).
    """
    shown = str(path) if path else "<survey>"
    if not isinstance(data, dict):
        raise InputError("the top level must be a JSON object {...}", path=shown)
    if data.get("format") != SURVEY_FORMAT:
        raise InputError(f"is {data.get('format')!r}, expected {SURVEY_FORMAT!r}", path=shown, field="format")
    root = Fields(data, shown, kind="survey")
    base_dir = Path(path).resolve().parent if path else Path.cwd()
    target = read_target(root.obj("target", "survey.target"))
    photos = [
        _read_photo(c, base_dir, check_files, require_photos)
        for c in root.list_of_objects("cameras", "survey.camera", required=True)
    ]
    if not photos:
        raise root.err("cameras", "is empty: list at least one camera")
    seen: set[str] = set()
    for i, c in enumerate(photos):
        if c.name in seen:
            raise root.err(f"cameras[{i}].name", f"{c.name!r} is used twice: camera names must be unique")
        seen.add(c.name)
    placements = [_read_placement(p) for p in root.list_of_objects("placements", "survey.placement")]
    ids: dict[str, int] = {}
    for i, p in enumerate(placements):
        if p.id in ids:
            raise root.err(f"placements[{i}].id", f"{p.id!r} is used twice: placement ids must be unique")
        ids[p.id] = i
    for i, p in enumerate(placements):
        for a in p.adjoins:
            if a not in ids:
                raise root.err(f"placements[{i}].adjoins", f"names {a!r}, which is not a placement id")
            if a == p.id:
                raise root.err(f"placements[{i}].adjoins", "a placement cannot adjoin itself")
    if placements:
        steps = {s for p in placements for s in p.steps}
        for i, c in enumerate(photos):
            if c.grid is not None and c.step is None and c.board_pose is None:
                raise root.err(
                    f"cameras[{i}].step",
                    "is missing: with 'placements' every photo of a grid needs the leapfrog step it was taken in",
                )
            if c.step is not None and c.grid is not None and c.step not in steps:
                raise root.err(
                    f"cameras[{i}].step",
                    f"is {c.step}, but no placement lies on the floor in that "
                    f"step (placements' steps: {sorted(steps)})",
                )
    _check_camera_ids(root, photos)
    _check_fit_sx(root, photos)
    sigma_px = root.number("sigma_px", minimum=SIGMA_PX_MIN, maximum=SIGMA_PX_MAX, what="a dot std in px")
    root.number("predicted_world_error_mm", positive=True)  # checked; kept in extra for the verdict
    known = {"format", "target", "cameras", "placements", "sigma_px"}  # the fields read into Survey
    return Survey(
        target=target,
        photos=tuple(photos),
        placements=tuple(placements),
        path=path,
        sigma_px=sigma_px,
        extra={k: v for k, v in data.items() if k not in known},
    )


def load_survey(path: PathLike, *, check_files: bool = True, require_photos: bool = True) -> Survey:
    """Read and validate a survey file (InputError naming file and field on any problem)."""
    return parse_survey(read_json(path), path=str(path), check_files=check_files, require_photos=require_photos)


def survey_to_dict(survey: Survey) -> dict:
    """A survey as docs/file_format.md JSON (image paths as given, relative to the survey file)."""
    t = survey.target
    out: dict[str, Any] = {
        "format": SURVEY_FORMAT,
        "target": {
            "tile_length_m": t.tile_length_m,
            "tile_width_m": t.tile_width_m,
            "dot_size_m": t.dot_size_m,
            "dot_polarity": t.dot_polarity,
            "dot_shape": t.dot_shape,
        },
    }
    photo_dicts = []
    for c in survey.photos:
        d: dict[str, Any] = {"name": c.name}
        if c.image_rel is not None:
            d["image"] = c.image_rel
        if c.points_px is not None:
            d["points_px"] = [None if not np.all(np.isfinite(p)) else [float(p[0]), float(p[1])] for p in c.points_px]
        if c.points_sigma_px is not None:
            d["points_sigma_px"] = [float(s) if np.isfinite(s) else None for s in c.points_sigma_px]
        d["image_size_px"] = list(c.image_size_wh)
        if not c.pixel_units:
            d["pixel_size_mm"] = list(c.pixel_size_mm)
        for key, val in (
            ("focal_length_mm", c.focal_length_mm),
            ("principal_point_px", c.principal_point_px),
            ("kappa1_per_mm2", c.kappa1_per_mm2),
            ("step", c.step),
            ("position_hint_m", c.position_hint_m),
            ("position_hint_tolerance_m", c.position_hint_tolerance_m),
            ("principal_point_std_px", c.principal_point_std_px),
            ("leftmost_dot", c.leftmost_dot_rc),
            ("camera_id", c.camera_id),
            ("dot_polarity", c.dot_polarity),
            ("look_at_m", c.look_at_m),
            ("board_pose", c.board_pose),
        ):
            if val is not None:
                d[key] = list(val) if isinstance(val, tuple) else val
        if c.fit_principal_point:
            d["fit_principal_point"] = True
        if c.fixed_pose:
            d["fixed_pose"] = True
        if c.lens_model != "kappa1":
            d["lens_model"] = c.lens_model
        if c.fit_sx is not None:
            d["fit_sx"] = c.fit_sx
        if c.roll_deg:
            d["roll_deg"] = c.roll_deg
        if c.grid is not None:
            d["grid"] = c.grid.to_dict()
        if c.points_world_m is not None:
            d["points_world_m"] = c.points_world_m.tolist()
        photo_dicts.append(d)
    out["cameras"] = photo_dicts
    if survey.placements:
        out["placements"] = [placement_to_dict(p) for p in survey.placements]
    if survey.sigma_px is not None:
        out["sigma_px"] = survey.sigma_px
    out.update(survey.extra)
    return out


def placement_to_dict(p: Placement) -> dict:
    d = {
        "id": p.id,
        "kind": p.kind,
        "corner_m": list(p.corner_m),
        "yaw_deg": p.yaw_deg,
        "steps": list(p.steps),
        "adjoins": list(p.adjoins),
        "surveyed": p.surveyed,
    }
    if p.check_only:
        d["check_only"] = True
    if p.sigma_m is not None:
        d["sigma_m"] = p.sigma_m
    if p.sigma_yaw_deg is not None:
        d["sigma_yaw_deg"] = p.sigma_yaw_deg
    return d


def save_survey(path: PathLike, survey: Survey) -> Path:
    return write_json(path, survey_to_dict(survey))


# ----------------------------------------------------------------------------- result
def load_result(path: PathLike) -> dict:
    """Read a result file (docs/file_format.md domino-result/1) and check the fields consumers rely on."""
    data = read_json(path, expected_format=RESULT_FORMAT)
    root = Fields(data, str(path), kind="result")
    for c in root.list_of_objects("cameras", "result.camera", required=True):
        c.string("name", required=True)
        status = c.string("status", required=True, choices=("ok", "failed"))
        if status == "ok":
            c.number("f_mm", required=True, positive=True)
            c.vector("image_size_px", 2, required=True, positive=True)
            c.vector("principal_point_px", 2, required=True)
            R = c.raw("R_cam_world")
            if not isinstance(R, list) or len(R) != 3 or any(not isinstance(r, list) or len(r) != 3 for r in R):
                raise c.err("R_cam_world", "must be a 3x3 list of lists")
            c.vector("t_cam_world_m", 3, required=True)
    return data
