"""bridge.scene_plan (domino sites as Blender objects) and bridge.render (Cycles photos, exact in
Tsai's model), checked against core's projection of the dots.

Accuracy tolerances (per dot, 640 x 480, dots ~40 px wide, 8 spp, read noise sigma = 2 levels):
the test estimator (``_render_helpers.find_dot_centroids``: Otsu + connected components, then a
coverage-weighted centroid in linear intensity) measures a dot's AREA centroid; its error comes
from the sensor noise and the Monte-Carlo noise over the ~300 edge pixels of each dot, ~0.02 px
per axis (measured: mean 0.02-0.03 px, max 0.06 px over 60 dots, flat light). ``AREA_TOL_PX`` =
0.12 px is ~5 sigma per dot. Every convention slip it guards against costs far more: a half-pixel
offset 0.5 px, a principal point / shift error or a flipped row order whole pixels, kappa1
applied the wrong way tens of pixels. Under the "room" light the illumination varies across
each dot (ceiling panels, sun), which tilts the coverage weights: ``ROOM_TOL_PX`` = 0.2 px.
Compared with ``cam.project(dot centre)`` instead, the region centroid carries the perspective
(and distortion) bias, computed exactly here from the projected outline: 0.1-0.45 px for these
views, so that comparison allows the bias plus ``AREA_TOL_PX``.
"""

from __future__ import annotations

import importlib
import json
import math
import types

import _render_helpers as H
import bpy
import numpy as np
import pytest

AREA_TOL_PX = 0.12
AREA_MEAN_TOL_PX = 0.05
ROOM_TOL_PX = 0.20
#: Blender stores vertices and matrix_world in float32: ~1e-6 relative over a 10 m site.
GEOM_TOL_M = 5e-6
SITE_FLOOR = [[-3.0, -3.0], [7.0, -3.0], [7.0, 6.0], [-3.0, 6.0]]
SITE_WALLS = [[[-3.0, 6.0], [2.0, 6.0]], [[3.0, 6.0], [7.0, 6.0]], [[7.0, -3.0], [7.0, 6.0]]]


@pytest.fixture(scope="module")
def m(addon):
    name = addon.__name__

    def mod(sub):
        return importlib.import_module(f"{name}.{sub}")

    return types.SimpleNamespace(
        scene_plan=mod("bridge.scene_plan"),
        render=mod("bridge.render"),
        target=mod("core.target"),
        synthetic=mod("core.sim.synthetic"),
        camera_model=mod("core.geometry.camera_model"),
    )


def _placements(m):
    P = m.target.Placement
    return [
        P("t00", "dotted", (0.0, 0.0), steps=(0,)),
        P("t01", "dotted", (1.02, 0.0), steps=(0, 1)),
        P("t02", "dotted", (0.0, 0.764), steps=(0,)),
        P("t03", "dotted", (1.02, 0.764), steps=(0, 1)),
        P("t04", "blank", (2.04, 0.0), steps=(1,)),
        P("t05", "half_width", (0.0, 1.528), steps=(1,)),
        P("t06", "half_length", (-0.6, -0.9), yaw_deg=-20.0),
        P("t07", "dotted", (4.6, -2.2), yaw_deg=30.0, steps=(2,)),
    ]  # out of the views below


def _build_site(m, scale_length=1.0):
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.unit_settings.scale_length = scale_length
    target = m.target.DominoTarget()
    placements = _placements(m)
    m.scene_plan.build_site(
        scene, floor_polygon_m=SITE_FLOOR, walls_m=SITE_WALLS, wall_height_m=2.5, placements=placements, target=target
    )
    return scene, target, placements


def _cameras(m):
    """Oblique views of the 4 x 4 dots of t00-t03; with kappa1 the grid sits off-centre, where the
    distortion moves the dots by 10-19 px."""
    look = m.synthetic.oblique_camera_looking_at
    return {
        "k0": look([1.0, 0.75, 0.0], distance_m=4.6, elevation_deg=45.0, azimuth_deg=250.0),
        "kpos": look(
            [1.55, 1.25, 0.0],
            distance_m=4.4,
            elevation_deg=52.0,
            azimuth_deg=290.0,
            kappa1_per_mm2=0.012,
            principal_point_px=(331.2, 228.7),
            roll_deg=8.0,
        ),
        "kneg": look(
            [-0.2, 0.1, 0.0],
            distance_m=4.2,
            elevation_deg=40.0,
            azimuth_deg=215.0,
            kappa1_per_mm2=-0.015,
            pixel_size_mm=(0.0074, 0.0078),
            sx=1.01,
        ),
    }


@pytest.fixture(scope="module")
def photos(m, tmp_path_factory):
    """Four 640 x 480 photos: k0, kpos (render_photos, flat light), kpos in room light, kneg in a
    scene whose unit scale is 0.01 (1 BU = 1 cm)."""
    out = tmp_path_factory.mktemp("photos")
    cams = _cameras(m)
    calls = []
    scene, target, placements = _build_site(m)
    res = m.render.render_photos(
        scene,
        {"k0": cams["k0"], "kpos": cams["kpos"]},
        str(out),
        samples=8,
        seed=3,
        lighting="flat",
        progress=lambda d, t, msg: calls.append((d, t)),
    )
    res["kpos_room"] = m.render.render_photo(
        scene, cams["kpos"], str(out / "kpos_room.png"), samples=8, seed=4, lighting="room"
    )
    scene, target, placements = _build_site(m, scale_length=0.01)
    res["kneg"] = m.render.render_photo(scene, cams["kneg"], str(out / "kneg.png"), samples=8, seed=5, lighting="flat")
    return types.SimpleNamespace(res=res, target=target, placements=placements, progress=calls)


def _dot_truth(m, cam, placements, target):
    dotted = [p for p in placements if p.kind == "dotted"]
    area = np.vstack([H.projected_area_centroids_px(cam, p, target) for p in dotted])
    centre = np.vstack([cam.project(np.column_stack([p.dot_centres_world_m(target), np.zeros(4)])) for p in dotted])
    w, h = cam.image_size_wh
    inside = np.all((area > 12) & (area < np.array([w, h]) - 12), axis=1)
    return area[inside], centre[inside]


# ---------------------------------------------------------------------------- scene building
@pytest.mark.parametrize("scale_length", [1.0, 0.001])
def test_tiles_read_back_and_follow_user_moves(m, scale_length):
    scene = bpy.context.scene
    scene.unit_settings.scale_length = scale_length
    target = m.target.DominoTarget()
    P = m.target.Placement
    placements = [
        P("a", "dotted", (1.25, -3.5), yaw_deg=0.0, steps=(0, 1), adjoins=("b",), sigma_m=0.0012),
        P("b", "blank", (2.27, -3.5), yaw_deg=90.0, steps=(1,), surveyed=True, sigma_yaw_deg=0.05),
        P("c", "half_length", (-4.0, 7.5), yaw_deg=-37.5),
        P("d", "half_width", (9.1, 0.3), yaw_deg=192.0),
    ]
    objs = m.scene_plan.build_tiles(scene, placements, target)
    assert [o.name for o in objs] == ["a", "b", "c", "d"]
    assert json.loads(objs[0]["domino_placement"])["kind"] == "dotted"
    assert m.scene_plan.read_tiles(scene) == placements  # untouched tiles: stored values exactly
    # the user slides tile "a" by (0.5, -0.25) m and turns it by 10 degrees
    obj = objs[0]
    obj.location.x += 0.5 / scale_length
    obj.location.y -= 0.25 / scale_length
    obj.rotation_euler.z += math.radians(10.0)
    a = m.scene_plan.read_tiles(scene)[0]  # (read_tiles updates matrix_world)
    assert a.corner_m == pytest.approx((1.75, -3.75), abs=GEOM_TOL_M)
    assert a.yaw_deg == pytest.approx(10.0, abs=1e-4)
    assert (a.kind, a.steps, a.adjoins, a.sigma_m) == ("dotted", (0, 1), ("b",), 0.0012)


@pytest.mark.parametrize("scale_length", [1.0, 0.01])
def test_dot_faces_lie_exactly_on_the_placement_dots(m, scale_length):
    scene = bpy.context.scene
    scene.unit_settings.scale_length = scale_length
    target = m.target.DominoTarget()
    placements = [
        m.target.Placement(k, k, (1.5 + i, -2.0 + 0.3 * i), yaw_deg=25.0 * i) for i, k in enumerate(m.target.TILE_KINDS)
    ]
    objs = m.scene_plan.build_tiles(scene, placements, target)
    bpy.context.view_layer.update()
    for p, obj in zip(placements, objs):
        me = obj.data
        M = np.array(obj.matrix_world)
        V = np.array([v.co[:] for v in me.vertices]) @ M[:3, :3].T + M[:3, 3]
        V *= scale_length
        dot_faces = [f for f in me.polygons if me.materials[f.material_index].name == "Domino Dot"]
        top = [f for f in me.polygons if f.normal.z > 0.5]
        assert len(dot_faces) == len(target.dot_centres_local_m(p.kind))
        L, W = target.tile_size_m(p.kind)
        assert sum(f.area for f in top) * scale_length**2 == pytest.approx(L * W, rel=1e-5)
        for f in top:
            assert np.all(V[list(f.vertices), 2] == 0.0)  # dots and board top: z = 0 exactly
        assert V[:, 2].min() == pytest.approx(-m.scene_plan.BOARD_THICKNESS_M, abs=1e-7)
        want = p.local_to_world_m(target.dot_corners_local_m(p.kind).reshape(-1, 2)).reshape(-1, 4, 2)
        for f in dot_faces:
            corners = V[list(f.vertices), :2]
            quad = want[np.argmin(np.linalg.norm(want.mean(axis=1) - corners.mean(axis=0), axis=1))]
            d = np.linalg.norm(corners[:, None, :] - quad[None, :, :], axis=2).min(axis=1)
            assert d.max() < GEOM_TOL_M


def test_materials_are_shared_and_rebuilding_does_not_duplicate(m):
    scene = bpy.context.scene
    target = m.target.DominoTarget()
    placements = _placements(m)[:3]
    m.scene_plan.build_tiles(scene, placements, target)
    m.scene_plan.build_tiles(scene, placements, target)
    m.scene_plan.build_floor(scene, SITE_FLOOR)
    m.scene_plan.build_floor(scene, [[0, 0], [1, 0], [1, 1]], texture=True)
    names = sorted(mat.name for mat in bpy.data.materials)
    assert names == ["Domino Board", "Domino Dot", "Domino Floor"]
    assert len([o for o in scene.objects if o.get("domino_placement")]) == 3
    assert len({o.data.name for o in scene.objects if o.get("domino_placement")}) == 1  # one mesh per kind
    assert bpy.data.images["Domino Floor Texture"].packed_file is not None  # saved in the .blend


@pytest.mark.parametrize("scale_length", [1.0, 0.01])
def test_floor_and_walls_geometry(m, scale_length):
    scene = bpy.context.scene
    scene.unit_settings.scale_length = scale_length
    ell = np.array([[0, 0], [0, 6], [4, 6], [4, 2], [9, 2], [9, 0]], float)  # concave, clockwise
    floor = m.scene_plan.build_floor(scene, ell)
    me = floor.data
    assert len(me.polygons) == 1 and me.polygons[0].normal.z > 0.99
    assert me.polygons[0].area * scale_length**2 == pytest.approx(4 * 6 + 5 * 2, rel=1e-6)
    V = np.array([v.co[:] for v in me.vertices]) * scale_length
    assert np.allclose(V[:, 2], m.scene_plan.FLOOR_Z_M, atol=1e-7)
    uv = np.array([d.uv[:] for d in me.uv_layers[0].data])
    loops = [lp.vertex_index for lp in me.loops]
    assert np.allclose(uv, V[loops, :2], atol=1e-5)  # UV = world XY in metres
    walls = m.scene_plan.build_walls(scene, np.array([[[0, 6], [2, 6]], [[3, 6], [4, 6]]]), 2.5)
    W = np.array([v.co[:] for v in walls.data.vertices]) * scale_length
    assert len(walls.data.polygons) == 12
    assert W[:, 2].max() == pytest.approx(2.5, abs=1e-6)
    assert sorted(set(np.round(W[:, 0], 5))) == [0, 2, 3, 4]  # the doorway 2 < x < 3 stays open
    assert sorted(set(np.round(W[:, 1], 5))) == [5.95, 6.05]
    assert m.scene_plan.build_walls(scene, np.zeros((0, 2, 2)), 2.5) is None


def test_site_survives_save_and_reload(m, tmp_path):
    scene, target, placements = _build_site(m)
    path = str(tmp_path / "site.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path, copy=True)
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    scene = bpy.context.scene
    assert m.scene_plan.read_tiles(scene) == placements
    img = bpy.data.images["Domino Floor Texture"]
    assert img.packed_file is not None and tuple(img.size) == (1024, 1024)
    px = np.empty(img.size[0] * img.size[1] * 4, np.float32)
    img.pixels.foreach_get(px)
    assert 0.3 < px[0::4].mean() < 0.75  # the concrete, not a blank image


def test_step_collections_and_show_step(m):
    scene = bpy.context.scene
    target = m.target.DominoTarget()
    P = m.target.Placement
    pl = [
        P("a", "dotted", (0, 0), steps=(0,)),
        P("b", "dotted", (1.02, 0), steps=(0, 1)),
        P("c", "blank", (2.04, 0), steps=(1, 2)),
        P("d", "blank", (0, 2)),
    ]
    parent = bpy.data.collections.new("Plan")
    scene.collection.children.link(parent)
    m.scene_plan.build_tiles(scene, pl, target, collection=parent, step_collections=True)
    steps = m.scene_plan.step_collections(scene)
    assert sorted(steps) == [0, 1, 2]
    assert [steps[s].name for s in (0, 1, 2)] == ["Step 00", "Step 01", "Step 02"]
    assert {s: sorted(o.name for o in c.objects) for s, c in steps.items()} == {0: ["a", "b"], 1: ["b", "c"], 2: ["c"]}
    assert sorted(o.name for o in parent.objects) == ["d"]
    assert sorted(p.id for p in m.scene_plan.read_tiles(scene)) == ["a", "b", "c", "d"]
    m.scene_plan.show_step(scene, 1)
    bpy.context.view_layer.update()
    assert {o.name: o.visible_get() for o in scene.objects} == {"a": False, "b": True, "c": True, "d": True}
    m.scene_plan.show_step(scene, None)
    bpy.context.view_layer.update()
    assert all(o.visible_get() for o in scene.objects)


def test_bad_input_is_refused(m):
    scene = bpy.context.scene
    target = m.target.DominoTarget()
    P = m.target.Placement
    with pytest.raises(ValueError, match="at least 3"):
        m.scene_plan.build_floor(scene, [[0, 0], [1, 0]])
    with pytest.raises(ValueError, match="zero length"):
        m.scene_plan.build_walls(scene, [[[1, 1], [1, 1]]], 2.5)
    with pytest.raises(ValueError, match="duplicate"):
        m.scene_plan.build_tiles(scene, [P("a", "dotted", (0, 0)), P("a", "blank", (2, 0))], target)
    with pytest.raises(ValueError, match="unknown tile kind"):
        m.scene_plan.build_tile(scene, P("z", "triangle", (0, 0)), target)
    m.scene_plan.build_tile(scene, P("a", "dotted", (0, 0)), target)
    cam = _cameras(m)["k0"]
    with pytest.raises(ValueError, match="lighting"):
        m.render.render_photo(scene, cam, "/nonexistent/x.png", lighting="disco")
    with pytest.raises(ValueError, match="kappa1"):
        m.render.render_photo(scene, cam.replace(kappa1_per_mm2=0.5), "/nonexistent/x.png")


# ---------------------------------------------------------------------------- rendering accuracy
@pytest.mark.parametrize("name", ["k0", "kpos", "kneg", "kpos_room"])
def test_rendered_dots_match_the_projected_dots(m, photos, name):
    photo = photos.res[name]
    cam = photo.camera
    area, centre = _dot_truth(m, cam, photos.placements, photos.target)
    assert len(area) == 16  # the 2 x 2 dotted tiles, whole in view
    gray, lin = H.load_gray_linear(photo.path)
    assert gray.shape == (cam.image_size_wh[1], cam.image_size_wh[0])
    found = H.find_dot_centroids(gray, lin)
    assert len(found) == 16  # no floor / wall blob passes for a dot
    got = H.match(found, area)
    err = np.hypot(*(got - area).T)
    tol = ROOM_TOL_PX if name.endswith("room") else AREA_TOL_PX
    assert np.all(err <= tol), err
    if not name.endswith("room"):
        assert err.mean() <= AREA_MEAN_TOL_PX
    bias = np.hypot(*(area - centre).T)  # perspective bias of region centroids
    assert bias.max() > 0.1
    assert np.all(np.hypot(*(got - centre).T) <= bias + tol)
    if cam.kappa1_per_mm2 != 0.0:  # the distortion really is in the photo
        pinhole = _dot_truth(m, cam.replace(kappa1_per_mm2=0.0), photos.placements, photos.target)[0]
        assert np.hypot(*(pinhole - area).T).max() > 3.0


@pytest.mark.parametrize("width_px,supersample", [(320, 2), (214, 3)])
def test_supersampled_photos_are_exact_too(m, tmp_path, width_px, supersample):
    scene, target, placements = _build_site(m)
    f = 640 / width_px  # the kpos view with bigger pixels
    cam = _cameras(m)["kpos"]
    cam = cam.replace(
        image_size_wh=(width_px, width_px * 3 // 4),
        pixel_size_mm=(0.0074 * f, 0.0074 * f),
        principal_point_px=((331.2 + 0.5) / f - 0.5, (228.7 + 0.5) / f - 0.5),
    )
    photo = m.render.render_photo(
        scene, cam, str(tmp_path / "ss.png"), samples=8, supersample=supersample, lighting="flat", seed=2
    )
    assert photo.render_size_wh[0] > supersample * width_px
    area, _ = _dot_truth(m, cam, placements, target)
    gray, lin = H.load_gray_linear(photo.path)
    got = H.match(H.find_dot_centroids(gray, lin, min_area_px=8), area)
    assert len(area) == 16
    assert np.all(np.hypot(*(got - area).T) <= AREA_TOL_PX)


def test_render_photos_reports_progress_and_sizes(photos):
    assert photos.progress == [(0, 2), (1, 2), (2, 2)]
    assert photos.res["k0"].render_size_wh == (640, 480)  # kappa1 = 0: rendered as is
    w, h = photos.res["kpos"].render_size_wh  # barrel: a wider pinhole render
    assert w > 640 and h > 480


def test_grid_finder_on_rendered_photos(addon, m, photos):
    # imported here, not in the fixture: a finder that fails to import fails this test (never a skip)
    # and leaves the module's other tests alone
    grid_finder = importlib.import_module(f"{addon.__name__}.core.detect.grid_finder")
    for name in ("k0", "kpos", "kneg"):
        photo = photos.res[name]
        _, centre = _dot_truth(m, photo.camera, photos.placements, photos.target)
        gray, _ = H.load_gray_linear(photo.path)
        det = grid_finder.find_grid(gray, 4, 4)
        assert det.found, (name, det.reason)
        got = H.match(det.points_px, centre, radius_px=3.0)
        err = np.hypot(*(got - centre).T)
        # the finder removes the perspective bias (0.1-0.45 px here); its local homographies do not
        # model kappa1's curvature, which costs up to ~0.25 px on these views (measured)
        assert np.all(err <= 0.4), (name, err)


# ---------------------------------------------------------------------------- photo pipeline
def _small_cam(m, w=80, h=60, **kw):
    cam = _cameras(m)["k0"]
    return cam.replace(
        image_size_wh=(w, h),
        principal_point_px=((w - 1) / 2, (h - 1) / 2),
        pixel_size_mm=(0.0074 * 640 / w, 0.0074 * 640 / w),
        **kw,
    )


def test_render_leaves_the_scene_as_it_was(m, tmp_path):
    scene, target, placements = _build_site(m)

    def datablocks():  # Blender's own "Render Result" image appears after any render
        return {
            k: sorted(n for n in getattr(bpy.data, k).keys() if n != "Render Result")
            for k in ("objects", "cameras", "lights", "worlds", "collections", "images", "materials", "meshes")
        }

    cover = bpy.data.objects.new("Floorplan", bpy.data.meshes.new("Floorplan"))  # would hide the whole site
    cover.data.from_pydata([(-9, -9, 0.5), (9, -9, 0.5), (9, 9, 0.5), (-9, 9, 0.5)], [], [(0, 1, 2, 3)])
    cover["domino_role"] = "floorplan"
    scene.collection.objects.link(cover)
    before = datablocks()
    r = scene.render
    state = (
        scene.camera,
        scene.world,
        r.engine,
        r.resolution_x,
        r.resolution_y,
        r.filepath,
        r.image_settings.file_format,
        scene.view_settings.view_transform,
    )
    cam = _small_cam(m, 160, 120, kappa1_per_mm2=0.01)
    photo = m.render.render_photo(
        scene, cam, str(tmp_path / "sub" / "x.png"), samples=4, lighting="room", noise_sigma=0.0
    )
    assert photo.camera is cam
    assert datablocks() == before
    assert (
        scene.camera,
        scene.world,
        r.engine,
        r.resolution_x,
        r.resolution_y,
        r.filepath,
        r.image_settings.file_format,
        scene.view_settings.view_transform,
    ) == state
    assert cover.hide_render is False
    gray, _ = H.load_gray_linear(photo.path)
    assert gray.shape == (120, 160)
    dotted = [p for p in placements if p.kind == "dotted"][:4]  # the floorplan must not hide them
    dots = np.vstack([cam.project(np.column_stack([p.dot_centres_world_m(target), np.zeros(4)])) for p in dotted])
    boards = cam.project(np.array([[*p.local_to_world_m([[0.51, 0.382]])[0], 0.0] for p in dotted]))
    level = [np.mean([gray[int(round(v)), int(round(u))] for u, v in uv]) for uv in (dots, boards)]
    assert level[0] > level[1] + 80


def test_sensor_noise_is_seeded_and_has_the_requested_sigma(m, tmp_path):
    import cv2

    scene, _, _ = _build_site(m)
    cam = _small_cam(m, 96, 72)
    kw = dict(samples=2, seed=11, lighting="flat", exposure_ev=-0.5)
    m.render.render_photo(scene, cam, str(tmp_path / "a.png"), noise_sigma=0.0, **kw)
    m.render.render_photo(scene, cam, str(tmp_path / "b.png"), noise_sigma=2.0, **kw)
    m.render.render_photo(scene, cam, str(tmp_path / "c.png"), noise_sigma=2.0, **kw)
    m.render.render_photo(scene, cam, str(tmp_path / "g.png"), noise_sigma=2.0, grayscale=True, **kw)
    a, b, c = (cv2.imread(str(tmp_path / f"{k}.png")).astype(float) for k in "abc")
    assert np.array_equal(b, c)  # same seed: the same photo
    keep = (a > 8) & (a < 247)  # away from clipping
    d = (b - a)[keep]
    # B - A = noise + two roundings (each uniform, variance 1/12): std sqrt(4 + 1/6) = 2.04;
    # the estimate over ~20k samples has a relative standard error of ~0.5 %
    assert d.std() == pytest.approx(math.sqrt(4.0 + 1.0 / 6.0), rel=0.05)
    assert abs(d.mean()) < 0.1
    assert cv2.imread(str(tmp_path / "g.png"), cv2.IMREAD_UNCHANGED).ndim == 2


def test_preview_shows_the_dots_where_its_mapping_says(m, tmp_path):
    import cv2

    scene, target, placements = _build_site(m)
    pv = m.render.render_preview_png(scene, str(tmp_path / "top.png"), resolution_px=320, samples=4)
    img = cv2.imread(pv.path, cv2.IMREAD_GRAYSCALE).astype(float)
    assert img.shape == (pv.image_size_wh[1], pv.image_size_wh[0])
    A = pv.px_from_world_xy
    for p in placements:
        if p.kind != "dotted":
            continue
        L, W = target.tile_size_m(p.kind)
        dots = p.dot_centres_world_m(target) @ A[:, :2].T + A[:, 2]
        board = p.local_to_world_m([[L / 2, W / 2]]) @ A[:, :2].T + A[:, 2]
        dot_level = np.mean([img[int(round(v)), int(round(u))] for u, v in dots])
        board_level = img[int(round(board[0, 1])), int(round(board[0, 0]))]
        assert dot_level > board_level + 80
    obl = m.render.render_preview_png(scene, str(tmp_path / "obl.png"), view="oblique", resolution_px=200, samples=2)
    assert obl.px_from_world_xy is None and cv2.imread(obl.path).shape[1] == 200
