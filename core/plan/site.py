"""The site: floor, walls, planned cameras and tile inventory (docs/file_format.md "Site JSON").

File format ``domino-site/1`` (JSON). Fields (units in the names; world frame of
:mod:`core.geometry.conventions`: metres, floor z = 0, +Z up):

- ``format``: ``"domino-site/1"`` (required).
- ``floor_m``: [[x, y], ...] >= 3 vertices of a simple polygon where tiles may lie (required).
- ``walls_m``: [[[x0, y0], [x1, y1]], ...] vertical wall segments from the floor up to
  ``wall_height_m``; they block views and tiles may not cross them (optional, default none).
  A doorway is a gap between two segments. Walls have zero thickness: tiles on both sides of a
  wall may touch through a doorway gap; to make tiles bridge a thick wall's doorway, give both
  faces of the wall as segments.
- ``wall_height_m``: > 0 (optional, default 2.5).
- ``floorplan``: optional ``{"image": "plan.png", "pixels_per_m": 40.0, "origin_px": [u0, v0]}``:
  an image of the floor, relative to the site file; world (x, y) is at pixel
  ``(u0 + x * pixels_per_m, v0 - y * pixels_per_m)`` (image v runs down, world y up).
- ``cameras``: [{``name``, ``position_m`` [x, y, z], ``look_at_m`` [x, y, z], ``roll_deg``
  (optional, 0), ``image_size_px`` [W, H], ``pixel_size_mm`` [dx', dy], ``focal_length_mm``,
  ``principal_point_px`` (optional, image centre), ``kappa1_per_mm2`` (optional, 0)}]: planned
  pinhole cameras; names unique. ``roll_deg`` turns the camera about its optical axis
  (:func:`core.geometry.transforms.look_at_cv`).
- ``inventory``: {"dotted": 8, "blank": 2, "half_length": 1, "half_width": 1}: tiles available
  (missing kinds are 0; ``dotted`` defaults to 8 when the whole field is missing).
- ``target``: optional {"tile_length_m", "tile_width_m", "dot_size_m", "dot_polarity", "dot_shape"}.
- ``lattice`` (extension): optional {"origin_m": [x, y], "yaw_deg": 0.0}: world XY of dot (0, 0)
  and the direction of the tiles' length. Default: yaw 0 and tile corners on the floor's
  bounding-box corner (:meth:`core.plan.layout.Lattice.for_floor`).
- ``name`` (extension): optional free text.

:func:`load_site` validates everything and raises ONE :class:`core.errors.InputError` naming
the file, the JSON path of the bad field (e.g. ``cameras[3].position_m``) and what to change.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InputError
from ..geometry.camera_model import TsaiCamera
from ..geometry.conventions import image_centre_px
from ..geometry.transforms import look_at_cv
from ..io.fields import KNOWN_FIELDS
from ..io.limits import MAX_CAMERA_SIDE_PX, MAX_POLYGON_VERTICES
from ..io.reader import Fields, read_json_file
from ..target import DOT_SHAPES, TILE_KINDS, DominoTarget
from .layout import Lattice, polygon_area_m2, polygon_is_simple

if TYPE_CHECKING:
    from typing import Any

    from ..hints import PathLike

SITE_FORMAT = "domino-site/1"
DEFAULT_WALL_HEIGHT_M = 2.5
DEFAULT_INVENTORY = {"dotted": 8, "blank": 0, "half_length": 0, "half_width": 0}


def _ro(a, shape) -> np.ndarray:
    arr = np.array(a, dtype=float).reshape(shape)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class SiteCamera:
    """A planned camera: a pinhole (optionally with Tsai's kappa1) aimed with look-at.

    Attributes:
        name: unique name.
        position_m: (x, y, z) world position of the centre of projection, metres.
        look_at_m: (x, y, z) world point on the optical axis, metres.
        roll_deg: turn about the optical axis (right-handed about the OpenCV +z).
        image_size_wh: (W, H) px (the site file's ``image_size_px``).
        pixel_size_mm: effective pixel size (dx', dy), mm.
        focal_length_mm: f, mm.
        principal_point_px: (Cx, Cy) or None for the image centre ((W - 1) / 2, (H - 1) / 2).
        kappa1_per_mm2: Tsai's radial distortion, mm^-2.
    """

    name: str
    position_m: tuple[float, float, float]
    look_at_m: tuple[float, float, float]
    roll_deg: float = 0.0
    image_size_wh: tuple[int, int] = (640, 480)
    pixel_size_mm: tuple[float, float] = (0.0074, 0.0074)
    focal_length_mm: float = 6.0
    principal_point_px: tuple[float, float] | None = None
    kappa1_per_mm2: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "position_m", tuple(float(x) for x in self.position_m))
        object.__setattr__(self, "look_at_m", tuple(float(x) for x in self.look_at_m))
        object.__setattr__(self, "image_size_wh", tuple(int(x) for x in self.image_size_wh))
        object.__setattr__(self, "pixel_size_mm", tuple(float(x) for x in self.pixel_size_mm))
        if self.principal_point_px is not None:
            object.__setattr__(self, "principal_point_px", tuple(float(x) for x in self.principal_point_px))

    @property
    def principal_point_or_centre_px(self) -> tuple[float, float]:
        return self.principal_point_px if self.principal_point_px is not None else image_centre_px(self.image_size_wh)

    def to_camera(self) -> TsaiCamera:
        """The planned :class:`TsaiCamera` (look-at pose via :func:`core.geometry.transforms.look_at_cv`)."""
        R, t = look_at_cv(np.array(self.position_m), np.array(self.look_at_m), self.roll_deg)
        return TsaiCamera(
            f_mm=self.focal_length_mm,
            kappa1_per_mm2=self.kappa1_per_mm2,
            principal_point_px=self.principal_point_or_centre_px,
            sx=1.0,
            pixel_size_mm=self.pixel_size_mm,
            image_size_wh=self.image_size_wh,
            R_cam_world=R,
            t_cam_world_m=t,
        )

    def to_dict(self) -> dict:
        d = {
            "name": self.name,
            "position_m": list(self.position_m),
            "look_at_m": list(self.look_at_m),
            "roll_deg": self.roll_deg,
            "image_size_px": list(self.image_size_wh),
            "pixel_size_mm": list(self.pixel_size_mm),
            "focal_length_mm": self.focal_length_mm,
        }
        if self.principal_point_px is not None:
            d["principal_point_px"] = list(self.principal_point_px)
        if self.kappa1_per_mm2:
            d["kappa1_per_mm2"] = self.kappa1_per_mm2
        return d


@dataclass(frozen=True)
class Inventory:
    """Tiles available, by kind (docs/file_format.md tile kinds)."""

    dotted: int = 8
    blank: int = 0
    half_length: int = 0
    half_width: int = 0

    def count(self, kind: str) -> int:
        if kind not in TILE_KINDS:
            raise ValueError(f"unknown tile kind {kind!r}")
        return int(getattr(self, kind))

    def as_dict(self) -> dict[str, int]:
        return {k: self.count(k) for k in TILE_KINDS}

    @property
    def total(self) -> int:
        return sum(self.as_dict().values())


@dataclass(frozen=True)
class Floorplan:
    """A floorplan image: world (x, y) -> pixel (u0 + x * ppm, v0 - y * ppm)."""

    image: str
    pixels_per_m: float
    origin_px: tuple[float, float]

    def world_to_pixel(self, xy_m: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy_m, dtype=float).reshape(-1, 2)
        return np.column_stack(
            [self.origin_px[0] + xy[:, 0] * self.pixels_per_m, self.origin_px[1] - xy[:, 1] * self.pixels_per_m]
        )


@dataclass(frozen=True, eq=False)
class Site:
    """A site to plan (docs/file_format.md "Site JSON"). Arrays are read-only.

    Attributes:
        floor_m: (N, 2) floor polygon, world metres.
        walls_m: (K, 2, 2) wall segments, world metres.
        wall_height_m: height of every wall.
        cameras: the planned cameras.
        inventory: tiles available.
        target: tile and dot dimensions.
        floorplan: optional floorplan image info.
        lattice_origin_m: world XY of lattice dot (0, 0) or None for the default.
        lattice_yaw_deg: direction of the tiles' length, degrees.
        name: optional description.
        base_dir: folder the site was loaded from ("" if built in code): floorplan paths are
            relative to it.
        extra: unknown top-level fields of the file, kept and written back as they were.
    """

    floor_m: np.ndarray
    walls_m: np.ndarray
    cameras: tuple[SiteCamera, ...]
    inventory: Inventory = field(default_factory=Inventory)
    target: DominoTarget = field(default_factory=DominoTarget)
    wall_height_m: float = DEFAULT_WALL_HEIGHT_M
    floorplan: Floorplan | None = None
    lattice_origin_m: tuple[float, float] | None = None
    lattice_yaw_deg: float = 0.0
    name: str = ""
    base_dir: str = ""
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "floor_m", _ro(self.floor_m, (-1, 2)))
        object.__setattr__(self, "walls_m", _ro(self.walls_m if len(self.walls_m) else np.zeros((0, 2, 2)), (-1, 2, 2)))
        object.__setattr__(self, "cameras", tuple(self.cameras))
        object.__setattr__(self, "wall_height_m", float(self.wall_height_m))

    @property
    def lattice(self) -> Lattice:
        """The dot lattice every tile of this site snaps to."""
        if self.lattice_origin_m is None:
            return Lattice.for_floor(self.floor_m, self.target, self.lattice_yaw_deg)
        return Lattice(self.lattice_origin_m, self.lattice_yaw_deg, self.target)

    def camera(self, name: str) -> SiteCamera:
        for c in self.cameras:
            if c.name == name:
                return c
        raise KeyError(name)

    def floorplan_path(self) -> str | None:
        if self.floorplan is None:
            return None
        return os.path.join(self.base_dir, self.floorplan.image) if self.base_dir else self.floorplan.image


# ----------------------------------------------------------------------------- validation
def site_from_dict(d: dict, *, path: str = "<site>", base_dir: str = "") -> Site:
    """Validate a parsed site JSON object and build a :class:`Site`.

    Fields are checked with the one field validator (:class:`core.io.reader.Fields`, the known
    fields of :mod:`core.io.fields`): an unknown field inside a camera, the target, the floorplan,
    the lattice or the inventory is refused naming the closest known name; unknown top-level
    fields are kept (``Site.extra``).

    Raises:
        InputError: the first problem found, naming ``path``, the field and what to change.
    """
    if not isinstance(d, dict):
        raise InputError("the top level must be a JSON object {...}", path=path)
    if d.get("format") != SITE_FORMAT:
        raise InputError(f'must be "{SITE_FORMAT}", got {json.dumps(d.get("format"))}', path=path, field="format")
    f = Fields(d, path, kind="site")
    # floor
    if "floor_m" not in d:
        raise f.err("floor_m", "missing: give the floor polygon as [[x, y], ...] in metres (at least 3 vertices)")
    fl = d["floor_m"]
    if not isinstance(fl, list) or len(fl) < 3:
        raise f.err("floor_m", "must be a list of at least 3 [x, y] vertices in metres")
    if len(fl) > MAX_POLYGON_VERTICES:
        raise f.err("floor_m", f"has {len(fl)} vertices (at most {MAX_POLYGON_VERTICES}): simplify the outline")
    floor = np.array([f.check_vector(p, f"floor_m[{k}]", 2, hint="[x, y] in metres") for k, p in enumerate(fl)])
    if abs(polygon_area_m2(floor)) < 1e-6:
        raise f.err("floor_m", "the polygon has zero area; list its vertices in order around the floor")
    if not polygon_is_simple(floor):
        raise f.err("floor_m", "the polygon crosses itself; list its vertices in order around the floor")
    # walls
    walls = []
    wl = d.get("walls_m", [])
    if not isinstance(wl, list):
        raise f.err("walls_m", "must be a list of segments [[x0, y0], [x1, y1]] in metres")
    if len(wl) > MAX_POLYGON_VERTICES:
        raise f.err("walls_m", f"has {len(wl)} segments (at most {MAX_POLYGON_VERTICES}): simplify the plan")
    for k, w in enumerate(wl):
        if not isinstance(w, list) or len(w) != 2:
            raise f.err(f"walls_m[{k}]", f"must be a segment [[x0, y0], [x1, y1]] in metres, got {json.dumps(w)[:60]}")
        a = f.check_vector(w[0], f"walls_m[{k}][0]", 2, hint="[x, y] in metres")
        b = f.check_vector(w[1], f"walls_m[{k}][1]", 2, hint="[x, y] in metres")
        if math.hypot(a[0] - b[0], a[1] - b[1]) < 1e-6:
            raise f.err(f"walls_m[{k}]", "the two ends coincide; give two different points or remove the wall")
        walls.append([a, b])
    wall_h = f.number("wall_height_m", default=DEFAULT_WALL_HEIGHT_M, positive=True)
    # target
    target = DominoTarget()
    t = f.obj("target", "site.target")
    if t is not None:
        L = t.number("tile_length_m", default=target.tile_length_m, positive=True)
        W = t.number("tile_width_m", default=target.tile_width_m, positive=True)
        ds = t.number("dot_size_m", default=target.dot_size_m, positive=True)
        pol = t.raw("dot_polarity", "light")
        if pol not in ("light", "dark"):
            raise t.err("dot_polarity", f'must be "light" or "dark", got {json.dumps(pol)}')
        if ds >= min(L, W) / 2:
            raise t.err(
                "dot_size_m",
                f"{ds} m dots do not fit the {L / 2:.3f} x {W / 2:.3f} m dot pitch; "
                "make them smaller than half the tile width",
            )
        shape = t.string("dot_shape", default=target.dot_shape, choices=DOT_SHAPES)
        target = DominoTarget(L, W, ds, pol, shape)
    # inventory
    inv = f.obj("inventory", "site.inventory")
    if inv is not None:
        counts = {k: inv.integer(k, default=0, nonneg=True) for k in TILE_KINDS}
        if counts["dotted"] < 1:
            raise inv.err("dotted", "must be at least 1 (a 3x3 dot grid needs 4 dotted tiles)")
        inventory = Inventory(**counts)
    else:
        inventory = Inventory(**DEFAULT_INVENTORY)
    # floorplan
    floorplan = None
    fp_f = f.obj("floorplan", "site.floorplan")
    if fp_f is not None:
        image = fp_f.string("image", required=True)
        if "\x00" in image:
            raise fp_f.err("image", "contains a NUL character: give the image file name, relative to the site file")
        ppm = fp_f.number("pixels_per_m", required=True, positive=True, what="pixels per metre (> 0)")
        org = fp_f.vector("origin_px", 2, default=(0.0, 0.0), hint="[u, v]: the pixel of world (0, 0)")
        floorplan = Floorplan(image, ppm, org)
    # lattice
    lat_origin, lat_yaw = None, 0.0
    lt = f.obj("lattice", "site.lattice")
    if lt is not None:
        lat_origin = lt.vector("origin_m", 2, hint="[x, y]: world XY of dot (0, 0) in metres")
        lat_yaw = lt.number("yaw_deg", default=0.0)
    # cameras
    cl = d.get("cameras")
    if not isinstance(cl, list) or not cl:
        raise f.err("cameras", "must be a non-empty list of cameras to plan")
    cams, names = [], set()
    for k, c in enumerate(f.list_of_objects("cameras", "site.camera")):
        fp = f"cameras[{k}]"
        name = c.string("name", required=True)
        if name in names:
            raise c.err("name", f"camera name {name!r} is used twice; give every camera its own name")
        names.add(name)
        for req in ("position_m", "look_at_m", "image_size_px", "pixel_size_mm", "focal_length_mm"):
            if not c.has(req):
                raise c.err(req, "missing")
        pos = c.vector("position_m", 3, required=True, hint="[x, y, z] in metres")
        if pos[2] <= 0:
            raise c.err("position_m", f"the camera is at height z = {pos[2]} m; mount it above the floor (z > 0)")
        look = c.vector("look_at_m", 3, required=True, hint="[x, y, z] in metres")
        if math.dist(pos, look) < 1e-6:
            raise c.err("look_at_m", "equals position_m; give the point the camera looks at")
        roll = c.number("roll_deg", default=0.0)
        size = c.vector(
            "image_size_px", 2, required=True, integer=True, positive=True, hint="[width, height] in pixels"
        )
        if max(size) > MAX_CAMERA_SIDE_PX:
            raise c.err("image_size_px", f"{list(size)} px is larger than any camera (at most {MAX_CAMERA_SIDE_PX})")
        pix = c.vector("pixel_size_mm", 2, required=True, positive=True, hint="[dx, dy] in mm (e.g. [0.0074, 0.0074])")
        if max(pix) > 1.0:
            raise c.err(
                "pixel_size_mm",
                f"{list(pix)} mm pixels are implausible; give the pixel pitch in millimetres (7.4 um = 0.0074)",
            )
        fmm = c.number("focal_length_mm", required=True, positive=True)
        pp = c.vector("principal_point_px", 2, hint="[Cx, Cy] in pixels")
        k1 = c.number("kappa1_per_mm2", default=0.0)
        cam = SiteCamera(name, pos, look, roll, size, pix, fmm, pp, k1)
        try:
            cam.to_camera()
        except ValueError as exc:
            raise InputError(f"cannot build the camera: {exc}", path=path, field=fp) from None
        cams.append(cam)
    name_txt = d.get("name", "")
    if not isinstance(name_txt, str):
        raise f.err("name", "must be a string")
    return Site(
        floor_m=floor,
        walls_m=np.array(walls, dtype=float).reshape(-1, 2, 2),
        cameras=tuple(cams),
        inventory=inventory,
        target=target,
        wall_height_m=wall_h,
        floorplan=floorplan,
        lattice_origin_m=lat_origin,
        lattice_yaw_deg=lat_yaw,
        name=name_txt,
        base_dir=base_dir,
        extra={k: v for k, v in d.items() if k not in KNOWN_FIELDS["site"]},
    )


def load_site(path: PathLike) -> Site:
    """Read and validate a site JSON file (:func:`core.io.reader.read_json_file`, then
    :func:`site_from_dict`).

    Raises:
        InputError: unreadable file, not UTF-8, invalid JSON or an invalid field (one message
            naming the file, the JSON path of the field and what to change).
    """
    path = os.fspath(path)
    d = read_json_file(path, what="site file")
    return site_from_dict(d, path=path, base_dir=os.path.dirname(os.path.abspath(path)))


def site_to_dict(site: Site) -> dict:
    """JSON-ready dict of a site (inverse of :func:`site_from_dict`)."""
    t = site.target
    d: dict[str, Any] = {"format": SITE_FORMAT}
    if site.name:
        d["name"] = site.name
    d.update(
        {
            "floor_m": site.floor_m.tolist(),
            "walls_m": site.walls_m.tolist(),
            "wall_height_m": site.wall_height_m,
        }
    )
    if site.floorplan is not None:
        d["floorplan"] = {
            "image": site.floorplan.image,
            "pixels_per_m": site.floorplan.pixels_per_m,
            "origin_px": list(site.floorplan.origin_px),
        }
    d["cameras"] = [c.to_dict() for c in site.cameras]
    d["inventory"] = site.inventory.as_dict()
    d["target"] = {
        "tile_length_m": t.tile_length_m,
        "tile_width_m": t.tile_width_m,
        "dot_size_m": t.dot_size_m,
        "dot_polarity": t.dot_polarity,
    }
    if t.dot_shape != "square":  # the default: written only when it is not
        d["target"]["dot_shape"] = t.dot_shape
    if site.lattice_origin_m is not None or site.lattice_yaw_deg:
        lat: dict[str, Any] = {"yaw_deg": site.lattice_yaw_deg}
        if site.lattice_origin_m is not None:
            lat["origin_m"] = list(site.lattice_origin_m)
        d["lattice"] = lat
    d.update({k: v for k, v in site.extra.items() if k not in d})
    return d


def write_json_atomic(path: PathLike, obj: Any) -> str:
    """Write JSON atomically (core.io.survey.write_json); returns the path as a string."""
    from ..io.survey import write_json

    return str(write_json(path, obj))


def save_site(site: Site, path: PathLike) -> str:
    """Write a site JSON atomically (temporary file in the same folder + ``os.replace``)."""
    return write_json_atomic(path, site_to_dict(site))
