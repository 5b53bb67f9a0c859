"""Synthetic photos of the current Blender scene rendered with Cycles (CPU), exact in Tsai's model.

Pipeline of :func:`render_photo` for a :class:`TsaiCamera` ``cam`` (W x H output):

1. For every output (distorted) pixel centre (i, j) compute the pixel a distortion-free camera
   with the same K would see, ``cam.undistort_pixels`` (Tsai: X_u = X_d (1 + kappa1 r_d^2),
   Olsen & Hoover 2001 eq. A.12-A.14). Their bounding box (+3 px) fixes an enlarged pinhole
   render camera: same f, sx, R, t and pixel pitch / ``supersample``, principal point shifted
   by the padding. It is written to a temporary Blender camera ("Domino Render Camera") through
   :mod:`bridge.cameras`, which also sets the scene's resolution and pixel aspect.
2. Cycles renders it to a float OpenEXR (scene-linear radiance; Blender's row 0 is the image
   BOTTOM, flipped on load). Pixel convention: (0, 0) = centre of the top-left pixel in both
   images, so render pixel u' = s (u + 0.5 + pad_left) - 0.5 for an undistorted pixel u.
3. Exact bilinear resampling at those float64 positions in linear radiance (numpy; cv2.remap
   would quantise the positions to 1/32 px). With kappa1 = 0 and no supersampling the render
   is the photo, untouched.
4. Exposure (fixed EV, or "auto": average metering capped against clipping), optional photon shot noise
   (Poisson, ``full_well_e`` electrons at white), the Standard view transform (sRGB OETF, as
   Blender's "Standard") to 8 bit, seeded Gaussian read noise in 8-bit levels, rounding, PNG.

The render is exact for ``cam``: a dot's area centroid in the photo equals the area centroid
of its projection through ``cam.project`` (within render and sensor noise), so ``cam`` is the
ground truth returned with the photo. Everything the session adds to the scene (lights, world,
camera) is removed afterwards and the scene's render settings are restored; the floorplan
reference (``domino.role == "FLOORPLAN"``) is hidden from the photos meanwhile.

Lighting presets (``lighting``): ``"room"`` ceiling panels over the site (3 m grid, +-20 %
strength, seeded), a dim ambient world and a low sun (uneven, wall shadows); ``"ceiling"`` panels
and ambient only; ``"sun"`` ambient and a sun; ``"flat"`` a uniform white world only;
``"scene"`` the scene's own world and lights, untouched.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
import time
from dataclasses import dataclass

import numpy as np

from ..core.geometry.camera_model import TsaiCamera
from ..core.progress import ProgressFn, call
from . import cameras, units

RENDER_CAMERA_NAME = "Domino Render Camera"
LIGHTING_PRESETS = ("room", "ceiling", "sun", "flat", "scene")
#: Extra undistorted pixels rendered around the sampled area (bilinear support + pixel filter).
_MARGIN_PX = 3
#: Largest render / photo pixel-count ratio accepted (strong barrel distortion needs more).
_MAX_RENDER_RATIO = 9.0


@dataclass(frozen=True, eq=False)
class RenderedPhoto:
    """One synthetic photo and its exact ground truth.

    Attributes:
        path: absolute path of the 8-bit PNG.
        camera: the exact camera of the photo (the TsaiCamera it was rendered for).
        render_size_wh: size (px) of the undistorted Cycles render behind it.
        exposure_scale: linear factor applied to the scene radiance before encoding.
        time_s: wall time of the whole photo (render + resampling + encoding).
    """

    path: str
    camera: TsaiCamera
    render_size_wh: tuple[int, int]
    exposure_scale: float
    time_s: float


@dataclass(frozen=True, eq=False)
class PreviewImage:
    """A top-down overview picture.

    Attributes:
        path: absolute path of the PNG.
        image_size_wh: (W, H) px.
        px_from_world_xy: (2, 3) affine map world XY metres -> pixel (u, v) (contract convention),
            for ``view="top"``; None for other views.
    """

    path: str
    image_size_wh: tuple[int, int]
    px_from_world_xy: np.ndarray | None


# ---------------------------------------------------------------------------- colour
def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """Blender's "Standard" view transform (sRGB OETF, IEC 61966-2-1): linear [0, 1] -> [0, 1]."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def srgb_decode(encoded: np.ndarray) -> np.ndarray:
    """Inverse of :func:`srgb_encode`: [0, 1] -> linear [0, 1]."""
    y = np.clip(np.asarray(encoded, dtype=np.float64), 0.0, 1.0)
    return np.where(y <= 0.04045, y / 12.92, np.power((y + 0.055) / 1.055, 2.4))


def _luminance(rgb: np.ndarray) -> np.ndarray:
    """Rec. 709 luminance of linear RGB (..., 3) -> (...)."""
    return np.asarray(rgb) @ np.array([0.2126, 0.7152, 0.0722])


def auto_exposure_scale(
    linear_rgb: np.ndarray, *, key: float = 0.20, highlight: float = 0.92, highlight_percentile: float = 99.7
) -> float:
    """Average metering capped against clipping: min(key / mean Y, highlight / P99.7(Y)).

    Args:
        linear_rgb: (..., 3) scene-linear RGB (the pixels to meter).
    """
    y = _luminance(np.asarray(linear_rgb, dtype=np.float64))
    mean = float(np.mean(y))
    hi = float(np.percentile(y, highlight_percentile))
    if not (mean > 0 and hi > 0):
        return 1.0
    return min(key / mean, highlight / hi)


# ---------------------------------------------------------------------------- geometry of the render
@dataclass(frozen=True, eq=False)
class _RenderPlan:
    render_cam: TsaiCamera
    map_uv: np.ndarray | None  # (H, W, 2) float64 sample positions in the render, or None


def _render_plan(cam: TsaiCamera, supersample: int) -> _RenderPlan:
    """The enlarged pinhole camera to render and where each photo pixel samples it."""
    w, h = cam.image_size_wh
    ss = int(supersample)
    if ss < 1:
        raise ValueError(f"supersample must be a positive integer, got {supersample}")
    if not cam.is_distorted and ss == 1:
        return _RenderPlan(cam, None)
    jj, ii = np.mgrid[0:h, 0:w]
    uv_d = np.column_stack([ii.ravel(), jj.ravel()]).astype(np.float64)
    uv_u = cam.undistort_pixels(uv_d)
    if not np.all(np.isfinite(uv_u)):
        raise ValueError(
            "kappa1 puts part of the image past the lens model's fold (those pixels see no ray); use a smaller |kappa1|"
        )
    umin, vmin = uv_u.min(axis=0)
    umax, vmax = uv_u.max(axis=0)
    pad_l = max(0, math.ceil(-umin + 0.5) + _MARGIN_PX)
    pad_r = max(0, math.ceil(umax - w + 1.5) + _MARGIN_PX)
    pad_t = max(0, math.ceil(-vmin + 0.5) + _MARGIN_PX)
    pad_b = max(0, math.ceil(vmax - h + 1.5) + _MARGIN_PX)
    w_r, h_r = ss * (w + pad_l + pad_r), ss * (h + pad_t + pad_b)
    if w_r * h_r > _MAX_RENDER_RATIO * ss * ss * w * h:
        raise ValueError(
            f"kappa1 = {cam.kappa1_per_mm2} mm^-2 needs a {w_r}x{h_r} render for a {w}x{h} "
            "photo; use a smaller |kappa1|"
        )
    cx, cy = cam.principal_point_px
    dx, dy = cam.pixel_size_mm
    render_cam = cam.replace(
        kappa1_per_mm2=0.0,
        image_size_wh=(w_r, h_r),
        pixel_size_mm=(dx / ss, dy / ss),
        principal_point_px=(ss * (cx + 0.5 + pad_l) - 0.5, ss * (cy + 0.5 + pad_t) - 0.5),
    )
    map_uv = np.column_stack([ss * (uv_u[:, 0] + 0.5 + pad_l) - 0.5, ss * (uv_u[:, 1] + 0.5 + pad_t) - 0.5])
    return _RenderPlan(render_cam, map_uv.reshape(h, w, 2))


def _box_filter(img: np.ndarray, ss: int) -> np.ndarray:
    """Pre-filter of a render supersampled ``ss`` times, before bilinear sampling at photo pixels.

    Odd ss: the samples fall on render pixel centres; an ss x ss box centred there averages the
    photo pixel's footprint. Even ss: the samples fall between render pixels, where bilinear
    interpolation already averages two neighbours, so the box is ss - 1 wide (weights 1/2, 1,
    ..., 1, 1/2 over ss + 1 pixels). Both kernels are symmetric: no shift of the image.
    """
    k = ss if ss % 2 else ss - 1
    if k <= 1:
        return img
    import cv2

    return cv2.blur(img.astype(np.float32), (k, k), borderType=cv2.BORDER_REPLICATE)


def bilinear_sample(img: np.ndarray, map_uv: np.ndarray) -> np.ndarray:
    """Exact bilinear interpolation of ``img`` (H, W[, C]) at float positions (h, w, 2) = (u, v) px.

    (0, 0) is the centre of the top-left pixel; positions outside are clamped to the border.
    """
    H, W = img.shape[:2]
    u = np.clip(map_uv[..., 0], 0.0, W - 1.0)
    v = np.clip(map_uv[..., 1], 0.0, H - 1.0)
    u0 = np.minimum(np.floor(u).astype(np.int64), W - 2)
    v0 = np.minimum(np.floor(v).astype(np.int64), H - 2)
    fu, fv = u - u0, v - v0
    if img.ndim == 3:
        fu, fv = fu[..., None], fv[..., None]
    a = img[v0, u0] * (1 - fu) + img[v0, u0 + 1] * fu
    b = img[v0 + 1, u0] * (1 - fu) + img[v0 + 1, u0 + 1] * fu
    return a * (1 - fv) + b * fv


# ---------------------------------------------------------------------------- scene helpers
#: Objects never rendered into photos (their ``domino.role``): the floorplan reference drawing.
_HIDDEN_ROLES = ("floorplan",)


def _role(obj) -> str:
    """An object's Domino role, lower case: custom property ``domino_role`` or ``obj.domino.role``."""
    role = obj.get("domino_role")
    if role is None:
        props = getattr(obj, "domino", None)
        role = getattr(props, "role", None) if props is not None else None
    return str(role or "").lower()


def _visible_mesh_objects(scene):
    return [o for o in scene.objects if o.type == "MESH" and not o.hide_render and o.visible_get()]


def site_bounds_m(scene) -> np.ndarray:
    """(2, 3) world min/max corner (metres) of the site: domino floor/tiles/walls, else every mesh.

    Raises:
        ValueError: the scene holds no visible mesh.
    """
    objs = [o for o in _visible_mesh_objects(scene) if _role(o) not in _HIDDEN_ROLES]
    site = [o for o in objs if _role(o) in ("floor", "tile", "walls", "wall")]
    objs = site or objs
    if not objs:
        raise ValueError("the scene has nothing to render: build the floor and tiles first")
    pts = []
    for o in objs:
        M = np.array(o.matrix_world)
        bb = np.array([tuple(c) for c in o.bound_box])
        pts.append(bb @ M[:3, :3].T + M[:3, 3])
    pts = units.bu_to_m(scene, np.vstack(pts))
    return np.vstack([pts.min(axis=0), pts.max(axis=0)])


def _new_world(name: str, colour, strength: float):
    import bpy

    world = bpy.data.worlds.new(name)
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    nt = world.node_tree
    nt.nodes.clear()
    bg = nt.nodes.new("ShaderNodeBackground")
    bg.inputs["Color"].default_value = (*colour, 1.0)
    bg.inputs["Strength"].default_value = strength
    out = nt.nodes.new("ShaderNodeOutputWorld")
    nt.links.new(bg.outputs["Background"], out.inputs["Surface"])
    world.color = colour
    world.cycles.sampling_method = "NONE"  # uniform sky: cosine-sampled bounces find it noise-free
    return world


class _RenderSession:
    """Adds lights, world and the render camera; configures Cycles; restores everything on exit."""

    _CYCLES_KEYS = (
        "device",
        "samples",
        "use_denoising",
        "use_adaptive_sampling",
        "seed",
        "use_animated_seed",
        "max_bounces",
        "diffuse_bounces",
        "glossy_bounces",
        "transmission_bounces",
        "transparent_max_bounces",
        "volume_bounces",
        "caustics_reflective",
        "caustics_refractive",
        "use_light_tree",
    )
    _RENDER_KEYS = (
        "engine",
        "resolution_x",
        "resolution_y",
        "resolution_percentage",
        "pixel_aspect_x",
        "pixel_aspect_y",
        "filepath",
        "use_compositing",
        "use_sequencer",
        "film_transparent",
        "use_border",
        "use_persistent_data",
    )
    _IMAGE_KEYS = ("file_format", "color_mode", "color_depth")

    def __init__(
        self,
        scene,
        *,
        lighting: str = "room",
        samples: int = 16,
        seed: int = 0,
        max_bounces: int = 3,
        lighting_seed: int = 0,
        light_height_m: float | None = None,
    ):
        if lighting not in LIGHTING_PRESETS:
            raise ValueError(f"unknown lighting {lighting!r}; use one of {', '.join(LIGHTING_PRESETS)}")
        if int(samples) < 1:
            raise ValueError(f"samples must be >= 1, got {samples}")
        self.scene = scene
        self.lighting = lighting
        self.samples = int(samples)
        self.seed = int(seed)
        self.max_bounces = int(max_bounces)
        self.lighting_seed = int(lighting_seed)
        self.light_height_m = light_height_m
        self._tmpdir = None
        self._saved: dict = {}
        self._created: list = []  # (collection_of_datablocks, datablock)
        self._hidden: list = []
        self.camera_obj = None

    # ------------------------------------------------------------ enter / exit
    def __enter__(self):
        try:
            return self._enter()
        except BaseException:
            self.__exit__(None, None, None)
            raise

    def _enter(self):
        import bpy

        scene = self.scene
        r, c = scene.render, scene.cycles
        self._saved = {
            "render": {k: getattr(r, k) for k in self._RENDER_KEYS},
            "image": {k: getattr(r.image_settings, k) for k in self._IMAGE_KEYS},
            "cycles": {k: getattr(c, k) for k in self._CYCLES_KEYS},
            "camera": scene.camera,
            "world": scene.world,
            "view": (
                scene.view_settings.view_transform,
                scene.view_settings.look,
                scene.view_settings.exposure,
                scene.view_settings.gamma,
            ),
        }
        self._tmpdir = tempfile.mkdtemp(prefix="domino_render_")
        r.engine = "CYCLES"
        r.resolution_percentage = 100
        r.use_compositing = False
        r.use_sequencer = False
        r.film_transparent = False
        r.use_border = False
        r.image_settings.file_format = "OPEN_EXR"
        r.image_settings.color_mode = "RGB"
        r.image_settings.color_depth = "32"
        scene.view_settings.view_transform = "Standard"
        scene.view_settings.look = "None"
        scene.view_settings.exposure = 0.0
        scene.view_settings.gamma = 1.0
        c.device = "CPU"
        c.samples = self.samples
        c.use_denoising = False
        c.use_adaptive_sampling = False
        c.seed = self.seed % (2**31)
        c.use_animated_seed = False
        c.max_bounces = self.max_bounces
        c.diffuse_bounces = min(self.max_bounces, 3)
        c.glossy_bounces = min(self.max_bounces, 1)
        c.transmission_bounces = 0
        c.transparent_max_bounces = 0
        c.volume_bounces = 0
        c.caustics_reflective = c.caustics_refractive = False
        c.use_light_tree = False  # a dozen lights: uniform light picking is faster here
        self._hidden = [o for o in scene.objects if _role(o) in _HIDDEN_ROLES and not o.hide_render]
        for o in self._hidden:
            o.hide_render = True  # reference drawings are not part of the physical site
        self._add_lighting()
        data = bpy.data.cameras.new(RENDER_CAMERA_NAME)
        self.camera_obj = bpy.data.objects.new(RENDER_CAMERA_NAME, data)
        scene.collection.objects.link(self.camera_obj)
        self._created += [(bpy.data.objects, self.camera_obj), (bpy.data.cameras, data)]
        scene.camera = self.camera_obj
        return self

    def __exit__(self, *exc):
        scene = self.scene
        if not self._saved:
            return False
        r = scene.render
        for k, v in self._saved["render"].items():
            setattr(r, k, v)
        for k, v in self._saved["image"].items():
            setattr(r.image_settings, k, v)
        for k, v in self._saved["cycles"].items():
            setattr(scene.cycles, k, v)
        scene.camera = self._saved["camera"]
        scene.world = self._saved["world"]
        for o in self._hidden:
            o.hide_render = False
        self._hidden = []
        vs = scene.view_settings
        vs.view_transform, vs.look, vs.exposure, vs.gamma = self._saved["view"]
        for coll, block in reversed(self._created):
            try:
                coll.remove(block)
            except ReferenceError:  # already gone (e.g. removed with its object)
                pass
        self._created.clear()
        self._saved = {}
        if self._tmpdir:
            shutil.rmtree(self._tmpdir, ignore_errors=True)
            self._tmpdir = None
        return False

    # ------------------------------------------------------------ lighting
    def _add_lighting(self) -> None:
        import bpy

        if self.lighting == "scene":
            return
        scene = self.scene
        s = units.metres_per_bu(scene)
        ambient = {"room": 0.25, "ceiling": 0.3, "sun": 0.35, "flat": 1.0}[self.lighting]
        world = _new_world("Domino Render World", (1.0, 0.98, 0.95), ambient)
        self._created.append((bpy.data.worlds, world))
        scene.world = world
        if self.lighting == "flat":
            return
        coll = bpy.data.collections.new("Domino Render Lighting")
        scene.collection.children.link(coll)
        self._created.append((bpy.data.collections, coll))
        rng = np.random.default_rng(self.lighting_seed)
        lo, hi = site_bounds_m(scene)
        if self.lighting in ("room", "ceiling"):
            height = self.light_height_m if self.light_height_m is not None else max(3.0, hi[2] + 0.3)
            spacing = 3.0
            nx = max(1, int(round((hi[0] - lo[0]) / spacing)))
            ny = max(1, int(round((hi[1] - lo[1]) / spacing)))
            sx_m, sy_m = (hi[0] - lo[0]) / nx, (hi[1] - lo[1]) / ny
            # an infinite grid of downward Lambertian panels of power P at cell area A gives the
            # floor an irradiance P / A; 0.55 pi makes a white floor as bright as 0.55 x a unit world
            power_w = 0.55 * math.pi * sx_m * sy_m / (s * s)
            for i in range(nx):
                for j in range(ny):
                    light = bpy.data.lights.new(f"Domino Ceiling Light {i}-{j}", "AREA")
                    light.shape = "SQUARE"
                    light.size = 0.6 / s
                    light.energy = power_w * float(rng.uniform(0.8, 1.2))
                    light.color = (1.0, 0.97, 0.92)
                    obj = bpy.data.objects.new(light.name, light)
                    obj.location = tuple(
                        units.m_to_bu(scene, [lo[0] + (i + 0.5) * sx_m, lo[1] + (j + 0.5) * sy_m, height])
                    )
                    obj.visible_camera = False
                    coll.objects.link(obj)
                    self._created += [(bpy.data.objects, obj), (bpy.data.lights, light)]
        if self.lighting in ("room", "sun"):
            strength = {"room": 0.3, "sun": 0.65}[self.lighting] * math.pi
            light = bpy.data.lights.new("Domino Sun", "SUN")
            light.energy = strength
            light.angle = math.radians(1.0)
            light.color = (1.0, 0.96, 0.88)
            obj = bpy.data.objects.new(light.name, light)
            el = math.radians(rng.uniform(25.0, 50.0) if self.lighting == "room" else rng.uniform(40.0, 65.0))
            az = rng.uniform(0.0, 2.0 * math.pi)
            d = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])  # to the sun
            obj.rotation_mode = "QUATERNION"
            from mathutils import Vector

            obj.rotation_quaternion = Vector(tuple(-d)).to_track_quat("-Z", "Y")
            coll.objects.link(obj)
            self._created += [(bpy.data.objects, obj), (bpy.data.lights, light)]

    # ------------------------------------------------------------ rendering
    def render_linear(self, render_cam: TsaiCamera) -> np.ndarray:
        """Render ``render_cam`` (kappa1 must be 0) -> (H, W, 3) float32 scene-linear, row 0 = top."""
        import bpy

        if render_cam.is_distorted:
            raise ValueError("render_linear needs a pinhole camera (kappa1 = kappa2 = 0)")
        scene = self.scene
        cameras.write_camera(render_cam, self.camera_obj, scene)
        scene.render.resolution_percentage = 100
        path = os.path.join(self._tmpdir, "render.exr")
        scene.render.filepath = path
        bpy.ops.render.render(write_still=True, scene=scene.name)
        img = bpy.data.images.load(path, check_existing=False)
        try:
            w, h = img.size
            if (w, h) != tuple(render_cam.image_size_wh):
                raise RuntimeError(f"Cycles wrote a {w}x{h} image for a {render_cam.image_size_wh} camera")
            buf = np.empty(w * h * img.channels, dtype=np.float32)
            img.pixels.foreach_get(buf)
            rgb = buf.reshape(h, w, img.channels)[::-1, :, :3]  # Blender row 0 = bottom
        finally:
            bpy.data.images.remove(img)
        os.remove(path)
        return np.ascontiguousarray(rgb)


# ---------------------------------------------------------------------------- photos
def _finish(
    linear: np.ndarray, out_png: str, *, exposure_ev, noise_sigma: float, full_well_e, rng, grayscale: bool
) -> float:
    """Exposure, shot noise, sRGB encoding, read noise, 8-bit PNG. Returns the exposure scale."""
    import cv2

    scale = auto_exposure_scale(linear) if exposure_ev is None else 2.0 ** float(exposure_ev)
    x = np.asarray(linear, dtype=np.float64) * scale
    if grayscale:
        x = _luminance(x)
    x = np.clip(x, 0.0, 1.0)
    if full_well_e is not None:
        if not full_well_e > 0:
            raise ValueError(f"full_well_e must be positive (electrons at white), got {full_well_e}")
        x = np.clip(rng.poisson(x * float(full_well_e)) / float(full_well_e), 0.0, 1.0)
    levels = srgb_encode(x) * 255.0
    if noise_sigma:
        if noise_sigma < 0:
            raise ValueError(f"noise_sigma must be >= 0 (8-bit levels), got {noise_sigma}")
        levels = levels + rng.normal(0.0, float(noise_sigma), size=levels.shape)
    out = np.clip(np.rint(levels), 0, 255).astype(np.uint8)
    os.makedirs(os.path.dirname(os.path.abspath(out_png)) or ".", exist_ok=True)
    if not cv2.imwrite(out_png, out if grayscale else out[:, :, ::-1]):
        raise OSError(f"could not write {out_png}: check the folder exists and is writable")
    return float(scale)


def _photo(
    session: _RenderSession,
    cam: TsaiCamera,
    out_png: str,
    *,
    supersample: int,
    exposure_ev,
    noise_sigma: float,
    full_well_e,
    seed: int,
    grayscale: bool,
) -> RenderedPhoto:
    t0 = time.perf_counter()
    out_png = os.path.abspath(out_png)
    plan = _render_plan(cam, supersample)
    linear = session.render_linear(plan.render_cam)
    if plan.map_uv is not None:
        linear = bilinear_sample(_box_filter(linear, supersample), plan.map_uv)
    rng = np.random.default_rng(seed)
    scale = _finish(
        linear,
        out_png,
        exposure_ev=exposure_ev,
        noise_sigma=noise_sigma,
        full_well_e=full_well_e,
        rng=rng,
        grayscale=grayscale,
    )
    return RenderedPhoto(
        path=out_png,
        camera=cam,
        render_size_wh=tuple(plan.render_cam.image_size_wh),
        exposure_scale=scale,
        time_s=time.perf_counter() - t0,
    )


def render_photo(
    scene,
    cam: TsaiCamera,
    out_png: str,
    *,
    samples: int = 16,
    noise_sigma: float = 2.0,
    seed: int = 0,
    lighting: str = "room",
    exposure_ev: float | None = None,
    full_well_e: float | None = None,
    supersample: int = 1,
    grayscale: bool = False,
    max_bounces: int = 3,
    lighting_seed: int = 0,
) -> RenderedPhoto:
    """A realistic 8-bit photo of the scene's current content through ``cam`` (Cycles CPU).

    Args:
        scene: the Blender scene (only render-visible objects appear; see :func:`scene_plan.show_step`).
        cam: the camera, Tsai's model including kappa1 (applied exactly, see the module docstring).
        out_png: output path (folders are created).
        samples: Cycles samples per pixel (no denoising, no adaptive sampling).
        noise_sigma: std of the Gaussian read noise, 8-bit levels (0: none).
        seed: seeds Cycles' sampling and the sensor noise.
        lighting: one of ``LIGHTING_PRESETS`` (module docstring).
        exposure_ev: linear radiance scale 2**EV (a white floor under a unit world has radiance
            0.8); None: automatic metering (:func:`auto_exposure_scale`).
        full_well_e: photon shot noise with this many electrons at white (None: no shot noise).
        supersample: render at this many times the resolution and box-filter (1 is exact enough:
            Cycles already integrates each pixel with its 1.5 px Blackman-Harris filter).
        grayscale: write a single-channel PNG (luminance) instead of RGB.
        max_bounces: Cycles light bounces.
        lighting_seed: seeds the lighting rig (light strengths, sun direction).

    Returns:
        :class:`RenderedPhoto` with the path and the exact ground-truth camera (``cam``).

    Raises:
        ValueError: bad options, a kappa1 too strong to render, or an empty scene.
    """
    with _RenderSession(
        scene, lighting=lighting, samples=samples, seed=seed, max_bounces=max_bounces, lighting_seed=lighting_seed
    ) as session:
        return _photo(
            session,
            cam,
            out_png,
            supersample=supersample,
            exposure_ev=exposure_ev,
            noise_sigma=noise_sigma,
            full_well_e=full_well_e,
            seed=seed,
            grayscale=grayscale,
        )


def render_photos(
    scene,
    cams: dict[str, TsaiCamera],
    out_dir: str,
    *,
    samples: int = 16,
    noise_sigma: float = 2.0,
    seed: int = 0,
    lighting: str = "room",
    exposure_ev: float | None = None,
    full_well_e: float | None = None,
    supersample: int = 1,
    grayscale: bool = False,
    max_bounces: int = 3,
    lighting_seed: int = 0,
    progress: ProgressFn | None = None,
) -> dict[str, RenderedPhoto]:
    """:func:`render_photo` for every camera, one lighting rig for all: ``out_dir/<name>.png``.

    Camera i (in ``cams`` order) uses seed ``seed + i``. ``progress(done, total, message)`` is
    called before the first photo and after each one.

    Returns:
        {name: RenderedPhoto}, in the order of ``cams``.
    """
    out_dir = os.path.abspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    total = len(cams)
    out: dict[str, RenderedPhoto] = {}
    call(progress, 0, total, "rendering photos")
    with _RenderSession(
        scene, lighting=lighting, samples=samples, seed=seed, max_bounces=max_bounces, lighting_seed=lighting_seed
    ) as session:
        for i, (name, cam) in enumerate(cams.items()):
            session.scene.cycles.seed = (seed + i) % (2**31)
            out[name] = _photo(
                session,
                cam,
                os.path.join(out_dir, f"{name}.png"),
                supersample=supersample,
                exposure_ev=exposure_ev,
                noise_sigma=noise_sigma,
                full_well_e=full_well_e,
                seed=seed + i,
                grayscale=grayscale,
            )
            call(progress, i + 1, total, f"rendered {name} ({out[name].time_s:.1f} s)")
    return out


# ---------------------------------------------------------------------------- overview
def render_preview_png(
    scene,
    out_png: str,
    *,
    view: str = "top",
    resolution_px: int = 1024,
    samples: int = 8,
    margin: float = 0.04,
    lighting: str = "flat",
    exposure_ev: float | None = None,
    lighting_seed: int = 0,
) -> PreviewImage:
    """An orthographic overview picture of the site (Cycles, no noise) for READMEs and reports.

    Args:
        view: ``"top"`` (looking straight down, world +X right, +Y up in the picture) or
            ``"oblique"`` (from the south-west, 50 degrees down).
        resolution_px: width of the picture (height follows the site's aspect, >= 16 px).
        samples: Cycles samples per pixel.
        margin: free border as a fraction of the site extent on every side.
        lighting: as in :func:`render_photo` (default ``"flat"``: shadowless, even floor).
        exposure_ev: None for automatic metering.

    Returns:
        :class:`PreviewImage`; for ``view="top"`` its ``px_from_world_xy`` maps world XY (m) to
        pixels, to overlay cameras or coverage.

    Raises:
        ValueError: unknown view or an empty scene.
    """
    import bpy
    from mathutils import Matrix

    if view not in ("top", "oblique"):
        raise ValueError(f"unknown view {view!r}; use 'top' or 'oblique'")
    lo, hi = site_bounds_m(scene)
    centre = (lo + hi) / 2.0
    if view == "top":
        R_wc = np.eye(3)  # Blender camera axes in world (columns)
    else:
        az, el = math.radians(225.0), math.radians(50.0)
        back = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])  # camera +Z
        right = np.cross([0.0, 0.0, 1.0], back)
        right /= np.linalg.norm(right)
        R_wc = np.column_stack([right, np.cross(back, right), back])
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    local = (corners - centre) @ R_wc  # coordinates in the camera axes
    ext = local.max(axis=0) - local.min(axis=0)
    mid = (local.max(axis=0) + local.min(axis=0)) / 2.0
    ext_x, ext_y = max(ext[0], 1e-3) * (1 + 2 * margin), max(ext[1], 1e-3) * (1 + 2 * margin)
    w = int(resolution_px)
    h = max(16, int(round(w * ext_y / ext_x)))
    ortho_m = max(ext_x, ext_y * w / h)
    pos = centre + R_wc @ np.array([mid[0], mid[1], local[:, 2].max() + 5.0])
    out_png = os.path.abspath(out_png)
    with _RenderSession(scene, lighting=lighting, samples=samples, seed=0, lighting_seed=lighting_seed) as session:
        cam_obj = session.camera_obj
        data = cam_obj.data
        data.type = "ORTHO"
        data.sensor_fit = "HORIZONTAL"
        data.ortho_scale = ortho_m / units.metres_per_bu(scene)
        data.clip_start = 0.01 / units.metres_per_bu(scene)
        data.clip_end = (local[:, 2].max() - local[:, 2].min() + 20.0) / units.metres_per_bu(scene)
        M = np.eye(4)
        M[:3, :3] = R_wc
        M[:3, 3] = units.m_to_bu(scene, pos)
        cam_obj.matrix_world = Matrix(M.tolist())
        r = scene.render
        r.resolution_x, r.resolution_y = w, h
        r.pixel_aspect_x = r.pixel_aspect_y = 1.0
        r.film_transparent = True  # meter the site only; background made white
        r.image_settings.color_mode = "RGBA"
        path = os.path.join(session._tmpdir, "preview.exr")
        r.filepath = path
        bpy.ops.render.render(write_still=True, scene=scene.name)
        img = bpy.data.images.load(path, check_existing=False)
        try:
            buf = np.empty(img.size[0] * img.size[1] * img.channels, dtype=np.float32)
            img.pixels.foreach_get(buf)
            rgba = buf.reshape(h, w, img.channels)[::-1]
        finally:
            bpy.data.images.remove(img)
        alpha = rgba[..., 3:4] if rgba.shape[2] == 4 else np.ones((h, w, 1), np.float32)
        site = alpha[..., 0] > 0.5
        scale = (
            auto_exposure_scale(rgba[site, :3] / alpha[site])
            if exposure_ev is None and site.any()
            else 2.0 ** float(exposure_ev or 0.0)
        )
        linear = rgba[..., :3] * scale + (1.0 - alpha) * 0.9  # premultiplied over light grey
        _finish(
            linear,
            out_png,
            exposure_ev=0.0,
            noise_sigma=0.0,
            full_well_e=None,
            rng=np.random.default_rng(0),
            grayscale=False,
        )
    A = None
    if view == "top":
        px_per_m = w / ortho_m  # the frame spans ortho_m metres across W pixels
        u0 = (w - 1) / 2.0 - px_per_m * (centre[0] + mid[0])
        v0 = (h - 1) / 2.0 + px_per_m * (centre[1] + mid[1])
        A = np.array([[px_per_m, 0.0, u0], [0.0, -px_per_m, v0]])
    return PreviewImage(path=out_png, image_size_wh=(w, h), px_from_world_xy=A)
