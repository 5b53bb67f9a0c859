"""Planning in Blender: the site read back from the scene, the leapfrog plan as tile objects in step
collections, steps on the timeline, coverage and prediction overlays, hand-placed tiles, exports, and
the error paths. Every operator result is compared with the core call on site_from_scene."""

import importlib
import json
import pathlib
import types

import bpy
import numpy as np
import pytest


def _mod(addon, name):
    return importlib.import_module(f"{addon.__name__}.{name}")


@pytest.fixture(scope="module")
def sample_path(addon, tmp_path_factory):
    return pathlib.Path(_mod(addon, "core.sim.sample_site").write_sample_site(tmp_path_factory.mktemp("sample")))


def _assert_close(a, b, path="", rtol=1e-6, atol=1e-6):
    """Recursive equality of JSON-like values, numbers within float32-level tolerances."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), (path, sorted(a), sorted(b) if isinstance(b, dict) else b)
        for k in a:
            _assert_close(a[k], b[k], f"{path}.{k}", rtol, atol)
    elif isinstance(a, (list, tuple)):
        assert isinstance(b, (list, tuple)) and len(a) == len(b), (path, a, b)
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_close(x, y, f"{path}[{i}]", rtol, atol)
    elif isinstance(a, (int, float)) and not isinstance(a, bool):
        assert abs(a - b) <= atol + rtol * abs(b), (path, a, b)
    else:
        assert a == b, (path, a, b)


def _import(sample_path, tmp_path):
    assert bpy.ops.domino.import_site(filepath=str(sample_path)) == {"FINISHED"}
    bpy.context.scene.domino.output_dir = str(tmp_path / "out")


def _visible_tile_ids(addon, scene):
    sp = _mod(addon, "bridge.scene_plan")
    shown = set()
    for coll in sp.step_collections(scene).values():
        if not coll.hide_viewport:
            shown |= {json.loads(o[sp.PLACEMENT_KEY])["id"] for o in coll.objects}
    return shown


# ----------------------------------------------------------------------------- site from the scene
def test_site_round_trip(addon, sample_path):
    site_mod, ss = _mod(addon, "core.plan.site"), _mod(addon, "bridge.scene_site")
    site = site_mod.load_site(sample_path)
    scene = bpy.context.scene
    _mod(addon, "operators.site").import_site_into_scene(scene, site)
    back = ss.site_from_scene(scene)
    want = site_mod.site_to_dict(site)
    got = site_mod.site_to_dict(back)
    _assert_close(want, got)
    for a, b in zip(site.cameras, back.cameras):
        ca, cb = a.to_camera(), b.to_camera()
        np.testing.assert_allclose(cb.R_cam_world, ca.R_cam_world, atol=1e-9)
        np.testing.assert_allclose(cb.t_cam_world_m, ca.t_cam_world_m, atol=1e-9)
    # and through the operator
    bpy.ops.wm.read_homefile(use_empty=True)
    assert bpy.ops.domino.import_site(filepath=str(sample_path)) == {"FINISHED"}
    _assert_close(site_mod.site_to_dict(site), site_mod.site_to_dict(ss.site_from_scene(bpy.context.scene)))


def test_site_round_trip_unit_scale(addon):
    site_mod, ss = _mod(addon, "core.plan.site"), _mod(addon, "bridge.scene_site")
    site = _mod(addon, "core.sim.sample_site").sample_site(with_floorplan=False)
    scene = bpy.context.scene
    scene.unit_settings.scale_length = 0.01  # 1 Blender unit = 1 cm
    _mod(addon, "operators.site").import_site_into_scene(scene, site)
    assert abs(ss.floor_object(scene).dimensions.x - 1150.0) < 1e-3
    want, got = site_mod.site_to_dict(site), site_mod.site_to_dict(ss.site_from_scene(scene))
    _assert_close(want, got)


def test_site_from_user_meshes_and_edited_camera(addon):
    ss, sc_mod = _mod(addon, "bridge.scene_site"), _mod(addon, "core.plan.site")
    scene = bpy.context.scene
    me = bpy.data.meshes.new("f")
    me.from_pydata([(0, 0, 0), (2, 0, 0), (4, 0, 0), (4, 3.3, 0), (0, 3.3, 0)], [], [(0, 1, 2, 3, 4)])
    floor = bpy.data.objects.new("my floor", me)
    scene.collection.objects.link(floor)
    floor.location = (1.0, 0.5, 0.0)
    floor.domino.role = "FLOOR"
    wm = bpy.data.meshes.new("w")  # a 2.4 m wall drawn as a thin box from (3, 0.5) to (3, 2.5)
    wm.from_pydata(
        [
            (3, 0.5, 0),
            (3.1, 0.5, 0),
            (3.1, 2.5, 0),
            (3, 2.5, 0),
            (3, 0.5, 2.4),
            (3.1, 0.5, 2.4),
            (3.1, 2.5, 2.4),
            (3, 2.5, 2.4),
        ],
        [],
        [(0, 1, 2, 3), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)],
    )
    wall = bpy.data.objects.new("my wall", wm)
    scene.collection.objects.link(wall)
    wall.domino.role = "WALL"
    with pytest.raises(RuntimeError, match="no planned cameras"):
        bpy.ops.domino.plan_leapfrog()
    cam = sc_mod.SiteCamera("c0", (1.5, 1.0, 2.6), (3.5, 2.5, 0.0), roll_deg=25.0)
    obj = _mod(addon, "bridge.cameras").create_camera(cam.to_camera(), "c0", scene)
    obj.domino.role = "PLANNED_CAMERA"
    obj.data.lens = 6.01  # edited in Blender: read from the Blender values, not the stored model
    site = ss.site_from_scene(scene)
    np.testing.assert_allclose(site.floor_m, [[1, 0.5], [5, 0.5], [5, 3.8], [1, 3.8]], atol=0)  # collinear vertex gone
    segs = {tuple(np.round(s.ravel(), 6)) for s in site.walls_m}
    assert (3.0, 0.5, 3.0, 2.5) in segs or (3.0, 2.5, 3.0, 0.5) in segs
    assert len(site.walls_m) == 4 and site.wall_height_m == 2.4
    c = site.cameras[0]
    assert abs(c.roll_deg - 25.0) < 1e-4 and abs(c.focal_length_mm - 6.01) < 1e-5
    np.testing.assert_allclose(c.look_at_m, cam.look_at_m, atol=1e-5)
    np.testing.assert_allclose(c.position_m, cam.position_m, atol=1e-5)


# ----------------------------------------------------------------------------- the plan
def test_plan_leapfrog_equals_core_and_steps(addon, sample_path, tmp_path, capsys):
    ss, lf, pio = _mod(addon, "bridge.scene_site"), _mod(addon, "core.plan.leapfrog"), _mod(addon, "core.io.plan")
    sp = _mod(addon, "bridge.scene_plan")
    _import(sample_path, tmp_path)
    scene = bpy.context.scene
    keep = bpy.data.objects.new("user empty", None)
    ss.plan_collection(scene).objects.link(keep)  # a user object inside the add-on's collection
    assert bpy.ops.domino.plan_leapfrog() == {"FINISHED"}
    out = capsys.readouterr().out
    core = lf.plan_site(ss.site_from_scene(scene))
    n = len(core.steps)
    assert f"12/12 cameras planned, {n} steps, {core.moves_total} tile moves" in out
    assert not core.unplanned
    stored = ss.stored_plan()
    want = pio.plan_to_dict(core)
    stored.pop("stats"), want.pop("stats")  # timings differ
    _assert_close(want, stored, atol=0, rtol=0)
    assert sorted(sp.step_collections(scene)) == list(range(n))
    assert sp.read_tiles(scene) == sorted(core.placements, key=lambda p: p.id)
    for pc in core.cameras:
        d = bpy.data.objects[pc.name].domino
        assert (d.step, d.grid_rows, d.grid_cols) == (pc.step, pc.grid.rows, pc.grid.cols)
        np.testing.assert_allclose(d.grid_origin_m, pc.grid.origin_m, atol=1e-6)
        np.testing.assert_allclose(d.grid_row_step_m, pc.grid.row_step_m, atol=1e-6)
        np.testing.assert_allclose(d.grid_col_step_m, pc.grid.col_step_m, atol=1e-6)
    files = tmp_path / "out"
    assert (files / "plan.json").is_file() and (files / "survey.json").is_file()
    assert len(list((files / "crew_sheets").glob("step_*.png"))) == n
    # show_step: only that step's tiles, the ones laid for it coloured, its camera(s) selected
    k = next(s.step for s in core.steps if s.cameras and s.step > 0)
    assert bpy.ops.domino.show_step(step=k) == {"FINISHED"}
    assert _visible_tile_ids(addon, scene) == set(core.steps[k].placements)
    moved = {p for p, _ in core.steps[k].moves}
    for o in ss.plan_tile_objects(scene):
        pid = json.loads(o[sp.PLACEMENT_KEY])["id"]
        assert np.allclose(o.color, ss.MOVED_RGBA) == o.show_wire == o.show_name == (pid in moved), pid
    assert {o.name for o in bpy.context.selected_objects} == set(core.steps[k].cameras)
    assert bpy.ops.domino.show_step(delta=1) == {"FINISHED"}
    assert scene.domino.active_step == k + 1
    # the timeline: frame start + j shows step j
    j = n - 1
    scene.frame_set(scene.frame_start + j)
    assert scene.domino.active_step == j
    assert _visible_tile_ids(addon, scene) == set(core.steps[j].placements)
    assert bpy.ops.domino.show_step(show_all=True) == {"FINISHED"}
    assert _visible_tile_ids(addon, scene) == {p.id for p in core.placements}
    # planning again replaces the plan's tiles, keeps the user's object
    assert bpy.ops.domino.plan_leapfrog() == {"FINISHED"}
    assert len(sp.tile_objects(scene)) == len(core.placements)
    assert "user empty" in bpy.data.objects and "user empty" in scene.objects


def test_predict_accuracy_and_export_site(addon, sample_path, tmp_path, capsys):
    ss, site_mod, lf = (
        _mod(addon, "bridge.scene_site"),
        _mod(addon, "core.plan.site"),
        _mod(addon, "core.plan.leapfrog"),
    )
    pred_mod, sio = _mod(addon, "core.plan.prediction"), _mod(addon, "core.io.survey")
    _import(sample_path, tmp_path)
    scene = bpy.context.scene
    with pytest.raises(RuntimeError, match="Plan Leapfrog first"):
        bpy.ops.domino.predict_accuracy()
    scene.domino.property_unset("output_dir")  # "//domino_out/" in an unsaved .blend: no files
    assert bpy.ops.domino.plan_leapfrog() == {"FINISHED"}
    assert "files not written" in capsys.readouterr().out
    scene.domino.sigma_px = 0.2
    assert bpy.ops.domino.predict_accuracy() == {"FINISHED"}
    assert "predicted centre std" in capsys.readouterr().out
    # operator == core: the survey skeleton plus the cameras' look-at, predicted at sigma 0.2 px
    site = ss.site_from_scene(scene)
    plan = lf.plan_site(site)
    sk = _mod(addon, "core.io.plan").survey_skeleton(site, plan)
    for c in sk["cameras"]:
        sc = site.camera(c.get("camera_id", c["name"]))  # extra photos <camera>.sNN name their camera
        c.update(look_at_m=list(sc.look_at_m), roll_deg=sc.roll_deg)
    pred = pred_mod.predict_survey(sio.parse_survey(sk, check_files=False, require_photos=False), 0.2)
    for c in pred.photos:
        if c.name not in bpy.data.objects:  # an extra photo of a fixed camera: no object of its own
            continue
        want = np.linalg.norm(c.network_centre_std_m) * 1000.0
        got = bpy.data.objects[c.name].domino.predicted_centre_std_mm
        assert got > 0 and abs(got - want) <= 1e-4 * want, (c.name, got, want)
    plane = next(o for o in scene.objects if o.get("domino_overlay") == ss.PREDICTION_TAG)
    assert plane.data.materials[0].node_tree.nodes[0].image is not None
    # one floor-error raster: the map's pixels are core.report.figures.floor_error_raster's on the floor cells
    figures, cov = _mod(addon, "core.report.figures"), _mod(addon, "core.plan.coverage")
    res = scene.domino.coverage_resolution_m
    plane, err, top = ss.show_prediction_map(scene, pred, site, res)  # (the operator's call, on this prediction)
    raster = cov.FloorRaster.for_floor(site.floor_m, res)
    cams = [types.SimpleNamespace(camera=c.camera, camera_cov=c.single_view_cov) for c in pred.photos]
    walls = np.asarray(site.walls_m, float).reshape(-1, 2, 2)
    want, _ = figures.floor_error_raster(
        cams, ss.RasterFrame(raster), site.floor_m, cell_px=1, walls=walls, wall_height_m=site.wall_height_m
    )
    np.testing.assert_array_equal(err, want)
    assert np.isfinite(want).sum() > 0.5 * raster.inside.sum()  # most of the floor is seen
    rgb, want_top = ss.error_rgb(want)
    assert top == want_top and plane["domino_error_top_mm"] == top
    rows, cols = raster.shape
    pixels = np.empty(rows * cols * 4, np.float32)
    plane.data.materials[0].node_tree.nodes[0].image.pixels.foreach_get(pixels)
    shown = np.round(pixels.reshape(rows, cols, 4)[::-1, :, :3] * 255).astype(np.uint8)
    np.testing.assert_array_equal(shown, rgb)
    # the exported site plans like the scene
    path = tmp_path / "exported" / "site.json"
    assert bpy.ops.domino.export_site(filepath=str(path)) == {"FINISHED"}
    again = site_mod.load_site(path)
    assert (path.parent / again.floorplan.image).resolve() == (sample_path.parent / "floorplan.png").resolve()
    from_file = lf.plan_site(again)
    assert from_file.moves_total == plan.moves_total
    pio = _mod(addon, "core.io.plan")
    want_plan, got_plan = pio.plan_to_dict(from_file), ss.stored_plan()  # the GUI plan
    want_plan.pop("stats"), got_plan.pop("stats")
    _assert_close(want_plan, got_plan, atol=0, rtol=0)
    want = site_mod.site_to_dict(site_mod.load_site(sample_path))
    got = site_mod.site_to_dict(again)
    want.pop("floorplan"), got.pop("floorplan")
    _assert_close(want, got)


# ----------------------------------------------------------------------------- coverage
def test_update_coverage_nadir_footprint(addon, sample_path, tmp_path, capsys):
    ss, cov_mod, tr = (
        _mod(addon, "bridge.scene_site"),
        _mod(addon, "core.plan.coverage"),
        _mod(addon, "core.geometry.transforms"),
    )
    Tsai = _mod(addon, "core.geometry.camera_model").TsaiCamera
    _import(sample_path, tmp_path)
    scene = bpy.context.scene
    h_m, f_mm, pix_mm, (w, h) = 2.5, 6.0, 0.0074, (640, 480)
    pos = np.array([8.6, 8.0, h_m])
    R, t = tr.look_at_cv(pos, pos - [0, 0, 1.0])
    nadir = Tsai.from_pinhole(
        f_mm=f_mm, pixel_size_mm=(pix_mm, pix_mm), image_size_wh=(w, h), R_cam_world=R, t_cam_world_m=t
    )
    obj = _mod(addon, "bridge.cameras").create_camera(nadir, "nadir", scene)
    obj.domino.role = "PLANNED_CAMERA"
    res = 0.02
    scene.domino.coverage_resolution_m = res
    assert bpy.ops.domino.update_coverage() == {"FINISHED"}
    assert "cameras see" in capsys.readouterr().out
    names = {o.name for o in scene.objects if o.get("domino_overlay") == ss.COVERAGE_TAG}
    assert {"Coverage density", "Coverage overlap"} <= names
    assert {f"{c} footprint" for c in [f"cam{i:02d}" for i in range(12)] + ["nadir"]} <= names
    # footprint of the nadir camera: the sensor scaled by h / f
    a_m, b_m = w * pix_mm * h_m / f_mm, h * pix_mm * h_m / f_mm
    fp = bpy.data.objects["nadir footprint"]
    xy = np.array([(fp.matrix_world @ v.co)[:2] for v in fp.data.vertices])
    area = 0.5 * abs(np.sum(xy[:, 0] * np.roll(xy[:, 1], -1) - np.roll(xy[:, 0], -1) * xy[:, 1]))
    # the outline runs through the centres of the boundary cells, each side 0 to 1 cell inside the true edge
    assert a_m * b_m - 2 * res * (a_m + b_m) <= area <= a_m * b_m + 1e-9, (area, a_m * b_m)
    cov = cov_mod.coverage_for_site(ss.site_from_scene(scene), resolution_m=res)
    mine = next(c for c in cov.cameras if c.name == "nadir")
    assert abs(mine.area_m2 - a_m * b_m) <= res * (a_m + b_m)
    notes = scene.domino.coverage_notes
    assert any(n.name == "nadir" and n.kind == "near_nadir" for n in notes)
    assert sum(n.kind == "blind_spot" for n in notes) == len(cov.blind_spots)
    assert len(notes) == len(cov.blind_spots) + len(cov.warnings)
    assert bpy.ops.domino.update_coverage() == {"FINISHED"}  # again: replaced, not duplicated
    assert sum(o.name.startswith("nadir footprint") for o in scene.objects) == 1


# ----------------------------------------------------------------------------- hand-placed tiles
def _dots_on_lattice(addon, scene, lattice, obj):
    ss = _mod(addon, "bridge.scene_site")
    p = ss.placement_of(scene, obj)
    uv = lattice.to_lattice(p.dot_centres_world_m(lattice.target))
    return len(uv) == 4 and np.abs(uv - np.rint(uv)).max() < 1e-5


def test_add_snap_fill_tiles(addon, sample_path, tmp_path):
    ss, sp = _mod(addon, "bridge.scene_site"), _mod(addon, "bridge.scene_plan")
    _import(sample_path, tmp_path)
    scene = bpy.context.scene
    lattice = ss.lattice_from_scene(scene)
    scene.cursor.location = (3.1, 5.3, 0.0)
    assert bpy.ops.domino.add_tile(kind="dotted") == {"FINISHED"}
    tile = bpy.context.view_layer.objects.active
    assert tile.get(sp.PLACEMENT_KEY) is not None and _dots_on_lattice(addon, scene, lattice, tile)
    centre = ss.placement_of(scene, tile).outline_world_m(lattice.target).mean(axis=0)
    assert np.all(np.abs(centre - [3.1, 5.3]) <= [0.255 + 1e-9, 0.191 + 1e-9])  # within half a pitch
    # the user slides and turns it; Snap Tiles puts it back on the lattice (also turned by 180 deg)
    tile.location.x += 0.13
    tile.location.y -= 0.07
    tile.rotation_euler.z += np.radians(183.0)
    bpy.context.view_layer.update()
    assert bpy.ops.domino.snap_tiles() == {"FINISHED"}
    assert _dots_on_lattice(addon, scene, lattice, tile)
    assert abs(ss.placement_of(scene, tile).yaw_deg - lattice.yaw_deg) < 1e-9
    # a copy (same stored id) gets its own id when snapped
    dup = tile.copy()
    scene.collection.objects.link(dup)
    dup.location.x += 1.5
    bpy.context.view_layer.update()
    for o in bpy.context.selected_objects:
        o.select_set(False)
    dup.select_set(True)
    assert bpy.ops.domino.snap_tiles() == {"FINISHED"}
    ids = [p.id for p in sp.read_tiles(scene)]
    assert len(ids) == len(set(ids)) == 2
    dup.rotation_euler.z += np.radians(90.0)
    bpy.context.view_layer.update()
    with pytest.raises(RuntimeError, match="no tile could be snapped"):
        bpy.ops.domino.snap_tiles()
    # fill a selected rectangle in room B: tiles inside it, on the lattice, none on the existing tiles
    me = bpy.data.meshes.new("r")
    me.from_pydata([(6.0, 4.0, 0), (9.0, 4.0, 0), (9.0, 6.5, 0), (6.0, 6.5, 0)], [], [(0, 1, 2, 3)])
    region = bpy.data.objects.new("region", me)
    scene.collection.objects.link(region)
    for o in bpy.context.selected_objects:
        o.select_set(False)
    region.select_set(True)
    before = {o.name for o in sp.tile_objects(scene)}
    assert bpy.ops.domino.fill_region(kind="dotted", fill_edges=False) == {"FINISHED"}
    new = [o for o in sp.tile_objects(scene) if o.name not in before]
    site = ss.site_from_scene(scene)
    lmap = _mod(addon, "core.plan.layout").build_lattice_map(site.floor_m, site.walls_m, lattice)
    core = _mod(addon, "core.plan.layout").fill_region(
        lmap, np.array([[6.0, 4.0], [9.0, 4.0], [9.0, 6.5], [6.0, 6.5]]), kind="dotted", fill_edges=False
    )
    assert len(new) == len(core) == 9  # 6 x 7 lattice cells in the rectangle: 3 x 3 tiles
    assert sorted(ss.placement_of(scene, o).corner_m for o in new) == sorted(p.corner_m for p in core)
    for o in new:
        assert _dots_on_lattice(addon, scene, lattice, o)
        dots = ss.placement_of(scene, o).dot_centres_world_m(lattice.target)
        assert np.all((dots >= [6.0, 4.0]) & (dots <= [9.0, 6.5]))


# ----------------------------------------------------------------------------- exports and errors
def test_dot_template_and_errors(addon, sample_path, tmp_path):
    cv2 = importlib.import_module("cv2")
    for op in (bpy.ops.domino.plan_leapfrog, bpy.ops.domino.update_coverage, bpy.ops.domino.fill_region):
        with pytest.raises(RuntimeError, match="no floor"):
            op()
    with pytest.raises(RuntimeError, match="no plan"):
        bpy.ops.domino.show_step()
    with pytest.raises(RuntimeError, match="save the .blend"):
        bpy.ops.domino.export_dot_template()
    with pytest.raises(RuntimeError, match="select the tile"):
        bpy.ops.domino.snap_tiles()
    path = tmp_path / "t.png"
    assert bpy.ops.domino.export_dot_template(kind="half_width", dpi=20.0, filepath=str(path)) == {"FINISHED"}
    img = cv2.imread(str(path))
    px_per_mm = 20.0 / 25.4
    assert img.shape[:2] == (round((382 + 80) * px_per_mm), round((1020 + 80) * px_per_mm))
    assert b"pHYs" in path.read_bytes()[:64]


def test_frame_handler_registered_once(addon):
    plan_ops = _mod(addon, "operators.plan")
    names = [h.__name__ for h in bpy.app.handlers.frame_change_post]
    assert names.count(plan_ops._domino_frame_change.__name__) == 1


def test_panels_draw(addon, sample_path, tmp_path):
    from _ui import draw_panels

    _import(sample_path, tmp_path)
    assert bpy.ops.domino.plan_leapfrog(crew_sheets=False) == {"FINISHED"}
    assert bpy.ops.domino.update_coverage() == {"FINISHED"}
    assert bpy.ops.domino.predict_accuracy() == {"FINISHED"}
    bpy.context.view_layer.objects.active = bpy.data.objects["cam00"]
    log = draw_panels(bpy.context, ["DOMINO_PT_main", "DOMINO_PT_site", "DOMINO_PT_tiles", "DOMINO_PT_cameras"])
    ops = {v for k, v, _ in log if k == "op"}
    assert {
        "domino.add_tile",
        "domino.snap_tiles",
        "domino.fill_region",
        "domino.plan_leapfrog",
        "domino.show_step",
        "domino.export_dot_template",
        "domino.update_coverage",
        "domino.predict_accuracy",
        "domino.export_site",
    } <= ops
    assert ("list", "DOMINO_UL_cameras", 12) in log
    labels = [v for k, v, _ in log if k == "label"]
    assert any(t.startswith("Predicted Centre ± ") and t.endswith("mm") for t in labels)
    statuses = [t for k, v, t in log if k == "op" and v == "domino.show_details"]
    assert any("12/12 planned" in t for t in statuses) and all(len(t) <= 40 for t in statuses)


def test_plan_leapfrog_close_loop_and_all_extra_photos_equal_plan_command(addon, sample_path, tmp_path):
    """Close Loop and All Extra Photos are `plan --close-loop / --all-extra-photos`: the same plan as the core
    with those options; without Extra Photos they are refused with one line, nothing planned."""
    ss, lf, pio = _mod(addon, "bridge.scene_site"), _mod(addon, "core.plan.leapfrog"), _mod(addon, "core.io.plan")
    _import(sample_path, tmp_path)
    scene = bpy.context.scene
    before = ss.stored_plan()
    with pytest.raises(RuntimeError, match="need Extra Photos"):
        bpy.ops.domino.plan_leapfrog(extra_photos=False, close_loop=True)
    assert ss.stored_plan() == before  # nothing planned
    assert bpy.ops.domino.plan_leapfrog(close_loop=True, all_extra_photos=True, crew_sheets=False) == {"FINISHED"}
    core = lf.plan_site(ss.site_from_scene(scene), lf.PlanOptions(close_loop=True, all_extra_photos=True))
    last = len(core.steps) - 1
    assert any(c.step == last and c.camera_name in core.steps[0].cameras for c in core.extra_photos)  # the loop
    stored, want = ss.stored_plan(), pio.plan_to_dict(core)
    stored.pop("stats"), want.pop("stats")  # timings differ
    _assert_close(want, stored, atol=0, rtol=0)
    skeleton = json.loads((tmp_path / "out" / "survey.json").read_text())
    assert {c["name"] for c in skeleton["cameras"]} == {c.name for c in core.photos}
    # the survey `plan --close-loop` writes: the loop camera's photos fit their principal point
    assert skeleton == json.loads(json.dumps(pio.survey_skeleton(ss.site_from_scene(scene), core)))
    loop = {c.camera_name for c in core.extra_photos if c.step == last and c.camera_name in core.steps[0].cameras}
    fit = {c["name"] for c in skeleton["cameras"] if c.get("fit_principal_point")}
    assert fit and fit == {c["name"] for c in skeleton["cameras"] if c.get("camera_id", c["name"]) in loop}
    assert ss.read_text_json(ss.SURVEY_TEXT) == skeleton  # what Calibrate builds its survey on


def test_plan_leapfrog_advanced_options_equal_plan_command(addon, sample_path, tmp_path):
    """The operator's Min Quality, Share Quality, Margin, Aim Tolerance and Survey Error are `plan
    --min-quality --share-quality --margin-px --aim-tolerance-deg --survey-sigma-mm`: the same plan and
    survey as the command writes."""
    ss, cli = _mod(addon, "bridge.scene_site"), _mod(addon, "cli")
    _import(sample_path, tmp_path)
    scene = bpy.context.scene
    scene.domino.survey_tiles = 2
    kw = dict(min_quality=0.4, share_quality=0.1, margin_px=10.0, aim_tolerance_deg=0.5, survey_sigma_mm=3.0)
    assert bpy.ops.domino.plan_leapfrog(crew_sheets=False, **kw) == {"FINISHED"}
    site_file = tmp_path / "from_scene.json"
    _mod(addon, "core.plan.site").save_site(ss.site_from_scene(scene), site_file)
    flags = ["--min-quality", "0.4", "--share-quality", "0.1", "--margin-px", "10", "--aim-tolerance-deg", "0.5"]
    flags += ["--survey-tiles", "2", "--survey-sigma-mm", "3", "--no-crew-sheets", "--no-coverage"]
    assert cli.main(["plan", str(site_file), "--out", str(tmp_path / "cli"), *flags]) == 0
    want = json.loads((tmp_path / "cli" / "plan.json").read_text())
    stored = ss.stored_plan()
    stored.pop("stats"), want.pop("stats")  # timings differ
    _assert_close(want, stored, atol=0, rtol=0)
    skeleton = json.loads((tmp_path / "out" / "survey.json").read_text())
    assert skeleton == json.loads((tmp_path / "cli" / "survey.json").read_text())
    assert {p["sigma_m"] for p in skeleton["placements"] if p.get("surveyed")} == {0.003}
    scene.domino.survey_tiles = 0


def test_replanning_keeps_photos_added_by_hand(addon, sample_path, tmp_path, capsys):
    """Plan Leapfrog again replaces the previous plan's further photos and keeps those added with Add Photos
    (their own step, grid and photo), saying how many it kept; an entry of an older .blend (never marked)
    named <camera>.sNN counts as planned."""
    _import(sample_path, tmp_path)
    scene = bpy.context.scene
    assert bpy.ops.domino.plan_leapfrog(all_extra_photos=True, crew_sheets=False) == {"FINISHED"}
    fixed = {o.name: o for o in bpy.data.objects if o.type == "CAMERA" and len(o.domino.photo_entries)}
    assert fixed, "the sample site's plan has further photos with All Extra Photos"
    cam = next(iter(fixed.values()))
    planned = sorted((e.name, e.step) for e in cam.domino.photo_entries)
    assert all(e.planned for e in cam.domino.photo_entries)
    (tmp_path / "hand01.png").write_bytes(b"not read by Add Photos")
    bpy.context.view_layer.objects.active = cam
    assert bpy.ops.domino.add_photos(directory=str(tmp_path), files=[{"name": "hand01.png"}]) == {"FINISHED"}
    hand = cam.domino.photo_entries["hand01"]
    assert not hand.planned
    hand.step, hand.board_pose = 3, "sheet01"
    old = cam.domino.photo_entries.add()  # as an older .blend kept a planned photo: no mark
    old.name, old.step = f"{cam.name}.s99", 99
    capsys.readouterr()
    assert bpy.ops.domino.plan_leapfrog(all_extra_photos=True, crew_sheets=False) == {"FINISHED"}
    out = capsys.readouterr().out
    assert "kept 1 photos added by hand (hand01)" in out, out
    entries = {e.name: e for e in cam.domino.photo_entries}
    assert sorted((n, e.step) for n, e in entries.items() if e.planned) == planned  # replaced by the new plan's
    assert f"{cam.name}.s99" not in entries
    kept = entries["hand01"]
    assert (kept.step, kept.board_pose, bpy.path.abspath(kept.photo_path)) == (
        3,
        "sheet01",
        str(tmp_path / "hand01.png"),
    )
    assert _mod(addon, "bridge.scene_survey").hand_added_entries(scene) == ["hand01"]
