"""Leapfrog planning: schedule validity on the sample site, leaps, doorways, reasons, round trips."""

import dataclasses
import json

import numpy as np
import pytest

from domino_grid.core.io.plan import plan_to_dict, survey_skeleton, survey_skeleton_from_dict
from domino_grid.core.plan.layout import build_lattice_map, dot_owners
from domino_grid.core.plan.leapfrog import (
    PlanOptions,
    TileGraph,
    analyse_view,
    classify_dots,
    grid_candidates,
    plan_site,
    validate_plan,
)
from domino_grid.core.plan.site import Inventory, Site, SiteCamera
from domino_grid.core.sim.sample_site import compact_site, sample_site
from domino_grid.core.sim.synthetic import oblique_camera_looking_at
from domino_grid.core.target import GridSpec

NAIVE = PlanOptions(strategy="cameras", order="site", reuse=False, merge=False, lookahead=0, predict=False)


def cam(name, pos, look, f_mm=6.0):
    return SiteCamera(name, pos, look, 0.0, (640, 480), (0.0074, 0.0074), f_mm)


@pytest.fixture(scope="module")
def sample():
    site = sample_site(with_floorplan=False)
    return site, plan_site(site)


def _hidden_independent(c, p, walls, h):
    """Is the sight line from c to floor point p blocked by a vertical wall rectangle? (plain loop)"""
    for (ax, ay), (bx, by) in walls:
        # solve c + t (p - c) = a + s (b - a) in the plane
        M = np.array([[p[0] - c[0], -(bx - ax)], [p[1] - c[1], -(by - ay)]])
        if abs(np.linalg.det(M)) < 1e-12:
            continue
        t, s = np.linalg.solve(M, np.array([ax - c[0], ay - c[1]]))
        if 1e-9 < t < 1 - 1e-7 and 0 <= s <= 1 and c[2] * (1 - t) <= h:
            return True
    return False


def test_every_sample_camera_is_planned_and_the_plan_is_valid(sample):
    site, plan = sample
    assert plan.unplanned == ()
    assert sorted(c.name for c in plan.cameras) == sorted(c.name for c in site.cameras)
    assert validate_plan(site, plan) == []
    assert plan.moves_total == sum(len(s.moves) for s in plan.steps)


def test_consecutive_steps_keep_an_anchor_and_grids_are_at_least_3x3(sample):
    site, plan = sample
    for k in range(1, len(plan.steps)):
        assert set(plan.steps[k].placements) & set(plan.steps[k - 1].placements)
    for c in plan.cameras:
        assert c.grid.rows >= 3 and c.grid.cols >= 3 and c.n_dots >= 9
    # Olsen & Hoover Sec. 5: the tile laid last stays into the next step
    for k in range(len(plan.steps) - 1):
        if plan.steps[k].moves:
            assert plan.steps[k].moves[-1][0] in plan.steps[k + 1].placements


def test_planning_is_invariant_to_rotating_the_building_and_its_lattice(sample):
    site, plan = sample
    a = np.radians(30.0)
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    o = np.array([3.0, -2.0])

    def rot(xy):
        return np.asarray(xy, dtype=float).reshape(-1, 2) @ R.T + o

    cams = tuple(
        dataclasses.replace(
            c, position_m=(*rot(c.position_m[:2])[0], c.position_m[2]), look_at_m=(*rot(c.look_at_m[:2])[0], 0.0)
        )
        for c in site.cameras
    )
    turned = dataclasses.replace(
        site,
        floor_m=rot(site.floor_m),
        walls_m=rot(site.walls_m).reshape(-1, 2, 2),
        cameras=cams,
        lattice_origin_m=tuple(rot(site.lattice.origin_m)[0]),
        lattice_yaw_deg=30.0,
    )
    p2 = plan_site(turned)
    assert p2.unplanned == () and validate_plan(turned, p2) == []
    assert p2.moves_total == plan.moves_total and len(p2.steps) == len(plan.steps)
    g1 = {c.name: c.grid for c in plan.cameras}
    for c in p2.cameras:
        assert np.allclose(c.grid.points_world_m()[:, :2], rot(g1[c.name].points_world_m()[:, :2]), atol=1e-6)


def test_each_photo_shows_exactly_its_grid_by_an_independent_check(sample):
    site, plan = sample
    target = site.target
    for pc in plan.cameras:
        placements = plan.step_placements(pc.step)
        grid_xy = pc.grid.points_world_m()[:, :2]
        owners = dot_owners(placements, target, grid_xy)
        assert all(len(o) == 1 and plan.placement(o[0]).kind == "dotted" for o in owners)
        camera = site.camera(pc.name).to_camera()
        w, h = camera.image_size_wh
        c = camera.position_m
        for p in placements:
            for xy in p.dot_centres_world_m(target):
                in_grid = np.min(np.linalg.norm(grid_xy - xy, axis=1)) < 1e-9
                corners = xy + np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * target.dot_size_m / 2
                uv = camera.project(np.column_stack([corners, np.zeros(4)]))
                inside = np.all((uv[:, 0] > -0.5) & (uv[:, 0] < w - 0.5) & (uv[:, 1] > -0.5) & (uv[:, 1] < h - 0.5))
                hidden = _hidden_independent(c, xy, site.walls_m, site.wall_height_m)
                if in_grid:
                    assert inside and not hidden, (pc.name, p.id)
                else:
                    centre = camera.project(np.array([[xy[0], xy[1], 0.0]]))[0]
                    centre_in = -0.5 < centre[0] < w - 0.5 and -0.5 < centre[1] < h - 0.5
                    assert not centre_in or hidden, (pc.name, p.id, "stray dot in view")


def test_inventory_limits_every_step(sample):
    site, plan = sample
    inv = site.inventory.as_dict()
    for k in range(len(plan.steps)):
        kinds = [p.kind for p in plan.step_placements(k)]
        for kind, n in inv.items():
            assert kinds.count(kind) <= n


def test_optimised_plan_moves_fewer_tiles_than_laying_every_camera_afresh(sample):
    site, plan = sample
    naive = plan_site(site, NAIVE)
    assert validate_plan(site, naive) == []
    assert naive.unplanned == ()
    assert plan.moves_total < naive.moves_total


def test_overlapping_views_share_grids():
    site = compact_site(6, seed=0)
    plan = plan_site(site)
    naive = plan_site(site, NAIVE)
    assert validate_plan(site, plan) == [] and plan.unplanned == ()
    assert any(len(s.cameras) > 1 for s in plan.steps)
    assert plan.moves_total <= 0.6 * naive.moves_total


def test_survey_skeleton_round_trips(sample):
    site, plan = sample
    d = json.loads(json.dumps(survey_skeleton(site, plan)))
    assert d["format"] == "domino-survey/1" and "image" not in d["cameras"][0]
    target, cams, placements = survey_skeleton_from_dict(d)
    assert target == site.target
    by_name = {c.name: c for c in plan.photos}
    assert sorted(by_name) == sorted(name for name, _, _ in cams)
    for name, step, grid in cams:
        g = by_name[name].grid
        assert step == by_name[name].step and (grid.rows, grid.cols) == (g.rows, g.cols)
        assert np.allclose(grid.points_world_m(), g.points_world_m(), atol=1e-6)
    assert [p.id for p in placements] == [p.id for p in plan.placements]
    for p, q in zip(placements, plan.placements):
        assert p.kind == q.kind and p.steps == q.steps and p.adjoins == q.adjoins
        assert np.allclose(p.corner_m, q.corner_m, atol=1e-6) and p.sigma_m == 0.0012 and p.sigma_yaw_deg == 0.05
        assert not p.surveyed
    pd = json.loads(json.dumps(plan_to_dict(plan)))
    assert pd["format"] == "domino-plan/1" and pd["moves_total"] == plan.moves_total
    assert [s["step"] for s in pd["steps"]] == list(range(len(plan.steps)))
    ids = {p.id for p in plan.placements}
    for s in pd["steps"]:
        assert {m["placement"] for m in s["moves"]} <= set(s["placements"]) <= ids
        assert all(m["from"] is None or m["from"] in ids for m in s["moves"])


def test_validator_catches_a_missing_grid_tile_and_a_lost_anchor(sample):
    site, plan = sample
    pc = plan.cameras[0]
    k = pc.step
    st = plan.steps[k]
    grid_tile = dot_owners(plan.step_placements(k), site.target, pc.grid.points_world_m()[:, :2])[0][0]
    broken = dataclasses.replace(st, placements=tuple(p for p in st.placements if p != grid_tile))
    bad = dataclasses.replace(plan, steps=plan.steps[:k] + (broken,) + plan.steps[k + 1 :])
    assert any("grid dot" in m for m in validate_plan(site, bad))
    k2 = next(k for k in range(1, len(plan.steps)) if plan.steps[k].moves)
    st2 = plan.steps[k2]
    kept = set(st2.placements) & set(plan.steps[k2 - 1].placements)
    cut = dataclasses.replace(st2, placements=tuple(p for p in st2.placements if p not in kept))
    bad2 = dataclasses.replace(plan, steps=plan.steps[:k2] + (cut,) + plan.steps[k2 + 1 :])
    assert any("keeps no placement" in m for m in validate_plan(site, bad2))


def test_long_corridor_is_crossed_by_leapfrog_transit_steps():
    floor = np.array([[0, 0], [24, 0], [24, 3], [0, 3]], dtype=float)
    cams = (cam("a", (0.3, 1.5, 2.7), (3.3, 1.5, 0.0)), cam("b", (23.7, 1.5, 2.7), (20.7, 1.5, 0.0)))
    site = Site(floor, np.zeros((0, 2, 2)), cams, Inventory(8, 0, 0, 0), wall_height_m=3.0)
    plan = plan_site(site)
    assert plan.unplanned == () and validate_plan(site, plan) == []
    transit = [s for s in plan.steps if not s.cameras]
    assert len(transit) >= 2
    # every leap keeps the tile laid last in the previous step (the paper's rule) and lays the others
    # ahead of it: the chain only moves forward, from the first camera photographed to the other
    for k in range(1, len(plan.steps)):
        prev = plan.steps[k - 1]
        assert prev.moves[-1][0] in plan.steps[k].placements
    sign = 1.0 if plan.steps[0].cameras == ("a",) else -1.0
    xs = [max(sign * plan.placement(p).corner_m[0] for p in s.placements) for s in plan.steps]
    assert all(b >= a for a, b in zip(xs, xs[1:])) and xs[-1] > xs[0] + 15.0


def _door_site(inventory):
    floor = np.array([[0, 0], [6, 0], [6, 6], [0, 6]], dtype=float)
    walls = np.array([[[0, 3], [2.0, 3]], [[2.6, 3], [6, 3]]], dtype=float)  # 0.6 m doorway
    cams = (cam("a", (0.3, 0.3, 2.7), (2.3, 1.8, 0.0)), cam("b", (5.7, 5.7, 2.7), (3.7, 4.2, 0.0)))
    return Site(floor, walls, cams, inventory, wall_height_m=3.0)


def test_a_narrow_doorway_is_bridged_with_a_half_tile():
    site = _door_site(Inventory(8, 0, 1, 0))
    plan = plan_site(site)
    assert plan.unplanned == () and validate_plan(site, plan) == []
    assert any(p.kind == "half_length" for p in plan.placements)
    no_half = plan_site(_door_site(Inventory(8, 0, 0, 0)))
    assert [n for n, _ in no_half.unplanned] == ["b"]
    assert "no chain of tiles" in no_half.unplanned[0][1]


def test_unplannable_cameras_get_reasons():
    floor = np.array([[0, 0], [8, 0], [8, 6], [0, 6]], dtype=float)
    walls = np.array([[[3.0, 0.0], [3.0, 6.0]]])
    cams = (
        cam("ok", (7.7, 0.3, 2.7), (5.8, 2.8, 0.0)),
        cam("sky", (1, 5, 2.7), (5, 5, 4.0)),
        cam("wall", (2.9, 3.0, 2.0), (5, 3, 0)),
    )
    site = Site(floor, walls, cams, Inventory(8, 0, 0, 0), wall_height_m=3.0)
    plan = plan_site(site)
    reasons = dict(plan.unplanned)
    assert [c.name for c in plan.cameras] == ["ok"]
    assert "no floor" in reasons["sky"]
    assert "blocked by a wall" in reasons["wall"]
    few = dataclasses.replace(site, inventory=Inventory(3, 0, 0, 0))
    assert "4 dotted tiles" in dict(plan_site(few).unplanned)["ok"]


def test_classify_dots_full_seen_and_hidden():
    camera = oblique_camera_looking_at(
        np.array([0.0, 0.0, 0.0]), distance_m=4.0, elevation_deg=45.0, azimuth_deg=180.0
    )  # camera on -x looking towards +x... at the origin
    centre = camera.project(np.zeros((1, 3)))[0]
    assert np.allclose(centre, [319.5, 239.5], atol=1e-6)
    # a dot at the origin is full; one far outside is unseen; one behind a wall is unseen
    walls = np.array([[[1.0, -3.0], [1.0, 3.0]]])
    dots = np.array([[0.0, 0.0], [0.0, 30.0], [1.6, 0.0]])
    full, seen, size = classify_dots(camera, dots, yaw_deg=0.0, dot_size_m=0.216, walls_m=walls, wall_height_m=3.0)
    assert full.tolist() == [True, False, False] and seen.tolist() == [True, False, False]
    # a dot cut by the image border is seen but not full
    border = camera.backproject_to_plane(np.array([[-0.5, 239.5]]))[0, :2]
    f2, s2, _ = classify_dots(
        camera, border[None], yaw_deg=0.0, dot_size_m=0.216, walls_m=np.zeros((0, 2, 2)), wall_height_m=3.0
    )
    assert s2.tolist() == [True] and f2.tolist() == [False]


def test_grid_candidates_are_full_rectangles_with_unseen_overhang():
    site = sample_site(with_floorplan=False)
    lm = build_lattice_map(site.floor_m, site.walls_m, site.lattice)
    g = TileGraph(lm)
    for sc in site.cameras[:4]:
        v = analyse_view(sc.name, sc.to_camera(), lm, site.walls_m, site.wall_height_m)
        cands = grid_candidates(v, lm, 8, PlanOptions(), g)
        assert cands, sc.name
        for c in cands[:10]:
            rect = {(c.a0 + x, c.b0 + y) for x in range(c.cols) for y in range(c.rows)}
            cells = {(a + x, b + y) for a, b in c.tiles for x in (0, 1) for y in (0, 1)}
            assert rect <= cells and all(v.full[a, b] for a, b in rect)
            assert not any(v.seen[a, b] for a, b in cells - rect)
            assert all(lm.tile_ok["full"][a, b] for a, b in c.tiles) and len(c.tiles) <= 8


def test_crew_sheets_zoom_on_big_sites_and_mark_new_tiles():
    from domino_grid.core.io.plan import _NEW_BGR, render_crew_sheet
    from domino_grid.core.sim.sample_site import grid_site

    site = grid_site(3, 2, seed=4)
    plan = plan_site(site, PlanOptions(order="tsp"))
    assert plan.unplanned == ()
    k = next(k for k, s in enumerate(plan.steps) if s.moves and s.cameras)
    img = render_crew_sheet(site, plan, k)
    orange = np.all(img == np.array(_NEW_BGR, np.uint8), axis=2)
    assert img.ndim == 3 and orange.sum() > 200 * len(plan.steps[k].moves)
    whole = render_crew_sheet(site, plan, k, min_px_per_m=0.0)  # no zoom: tiles drawn smaller
    assert np.all(whole == np.array(_NEW_BGR, np.uint8), axis=2).sum() < orange.sum()


# ----------------------------------------------------------------------------- shared blocks (issue 15)
@pytest.fixture(scope="module")
def room():
    from domino_grid.core.sim.planning_sites import room_site

    site = room_site(1)  # (its plan gains from extra photos: the tests below use them)
    return site, plan_site(site)


def test_overlapping_cameras_share_blocks_and_move_fewer_tiles_than_fresh_grids_and_the_greedy_cover(room):
    site, plan = room
    assert plan.unplanned == () and validate_plan(site, plan) == []
    n = len(site.cameras)
    # several cameras photograph one floor state; the plan lays far fewer tiles than 4 per camera
    assert max(len(s.cameras) for s in plan.steps) >= 3
    assert plan.moves_total <= 0.6 * 4 * n
    greedy = plan_site(site, PlanOptions(strategy="greedy", predict=False))
    assert validate_plan(site, greedy) == [] and greedy.unplanned == ()
    assert plan.moves_total <= greedy.moves_total
    cams = plan_site(site, PlanOptions(strategy="cameras", predict=False))
    assert plan.moves_total < cams.moves_total


def test_a_junction_with_cameras_spread_along_it_takes_under_0_6_of_fresh_tiles_and_fewer_than_greedy():
    """Issue 15's T junction as a new user sets it up (12 cameras along 3 m corridors): planned in at
    most 0.6 x 4 tiles per camera (0.6 x 48 = 28.8; 23 moves with the block search's beam of 96, 27
    with 32) and in fewer moves than the greedy set cover (31)."""
    from domino_grid.core.sim.planning_sites import t_junction_even_site

    site = t_junction_even_site(0)
    plan = plan_site(site, PlanOptions(predict=False))
    assert plan.unplanned == () and validate_plan(site, plan) == []
    assert plan.moves_total <= 0.6 * 4 * len(site.cameras)
    greedy = plan_site(site, PlanOptions(strategy="greedy", predict=False))
    assert validate_plan(site, greedy) == [] and plan.moves_total < greedy.moves_total


def test_every_step_lists_every_camera_it_shows_a_complete_grid(room):
    """Main and extra photos together: a step's cameras are all the (fixed) cameras that see a valid
    grid in it, and each appears there with a grid the validator accepts."""
    site, plan = room
    by_step = {}
    for c in plan.photos:
        by_step.setdefault(c.step, set()).add(c.camera_name)
        if c.is_extra:
            assert c.name == f"{c.camera}.s{c.step:02d}" and c.camera != c.name
    for k, st in enumerate(plan.steps):
        assert set(st.cameras) == by_step.get(k, set())
    assert plan.extra_photos  # on this site the fixed cameras see the neighbours' blocks
    assert plan.stats["predicted_with_mm"] < plan.stats["predicted_without_mm"]
    no_extra = plan_site(site, PlanOptions(extra_photos=False))
    assert no_extra.extra_photos == () and no_extra.moves_total == plan.moves_total
    assert no_extra.joint_dot_std_rms_mm is not None


def test_the_survey_names_extra_photos_with_camera_id_and_fixed_pose(room):
    from domino_grid.core.io.survey import parse_survey

    site, plan = room
    d = json.loads(json.dumps(survey_skeleton(site, plan)))
    assert d["predicted_world_error_mm"] == pytest.approx(plan.joint_dot_std_rms_mm, abs=1e-3)
    extra = {c.camera_name for c in plan.extra_photos}
    for c in d["cameras"]:
        cam = c["name"].split(".s")[0]
        if cam in extra:
            assert c["camera_id"] == cam and c["fixed_pose"] is True
        else:
            assert "camera_id" not in c and "fixed_pose" not in c
    survey = parse_survey(d, check_files=False, require_photos=False)
    fixed = {c.name: c.fixed_pose for c in survey.photos}
    assert sum(fixed.values()) == len(plan.extra_photos) + len(extra)
    pd = plan_to_dict(plan)
    for s in pd["steps"]:
        assert sorted({p["camera"] for p in s["photos"]}) == sorted(s["cameras"])


def test_calibrate_accepts_the_extra_photos(room):
    """Until the solver models one pose per fixed camera, the extra photos are photos sharing the
    camera's intrinsics: the joint solve takes them (every photo solved)."""
    from domino_grid.core.io.survey import parse_survey
    from domino_grid.core.pipeline import calibrate_survey
    from domino_grid.core.sim.synthetic import add_pixel_noise

    site, plan = room
    d = json.loads(json.dumps(survey_skeleton(site, plan)))
    rng = np.random.default_rng(3)
    for c in d["cameras"]:
        cam = site.camera(c.get("camera_id", c["name"])).to_camera()
        g = GridSpec(**c["grid"])
        c["points_px"] = add_pixel_noise(cam.project(g.points_world_m()), 0.05, rng).tolist()
    run = calibrate_survey(parse_survey(d))
    s = run.result["summary"]
    assert s["cameras_ok"] == len(d["cameras"]) and s["cameras_failed"] == 0


def test_no_tile_is_lifted_and_relaid_at_the_same_pose(sample):
    site, plan = sample
    for k in range(1, len(plan.steps)):
        lifted = set(plan.steps[k - 1].placements) - set(plan.steps[k].placements)
        laid = {plan.placement(p).corner_m + (plan.placement(p).kind,) for p, _ in plan.steps[k].moves}
        assert not {plan.placement(p).corner_m + (plan.placement(p).kind,) for p in lifted} & laid
    # the validator catches one: lay a copy of a tile that step k lifts, at its pose
    k = next(k for k in range(1, len(plan.steps)) if set(plan.steps[k - 1].placements) - set(plan.steps[k].placements))
    q = sorted(set(plan.steps[k - 1].placements) - set(plan.steps[k].placements))[0]
    copy_ = dataclasses.replace(plan.placement(q), id="t999", steps=(k,), adjoins=())
    st = plan.steps[k]
    bad_step = dataclasses.replace(st, placements=st.placements + ("t999",), moves=st.moves + (("t999", q),))
    bad = dataclasses.replace(
        plan,
        placements=plan.placements + (copy_,),
        steps=plan.steps[:k] + (bad_step,) + plan.steps[k + 1 :],
        moves_total=plan.moves_total + 1,
    )
    assert any("same pose" in m for m in validate_plan(site, bad))


# ----------------------------------------------------------------------------- large floors (issue 14, item 8)
def _cluster(offset=(0.0, 0.0)):
    ox, oy = offset
    return tuple(
        cam(f"c{k}", (ox + x, oy + y, 2.8), (ox + lx, oy + ly, 0.0))
        for k, (x, y, lx, ly) in enumerate(
            [(20.0, 20.0, 23.0, 22.0), (28.0, 20.0, 25.0, 22.5), (24.0, 27.0, 24.0, 23.5), (34.0, 24.0, 31.0, 24.0)]
        )
    )


def test_a_huge_floor_is_planned_on_what_the_cameras_see_like_a_small_one():
    small = Site(
        np.array([[0, 0], [60, 0], [60, 60], [0, 60]], float), np.zeros((0, 2, 2)), _cluster(), Inventory(8, 2, 1, 1)
    )
    huge = dataclasses.replace(small, floor_m=np.array([[0, 0], [1000, 0], [1000, 1000], [0, 1000]], float))
    opt = PlanOptions(predict=False)
    p_small, p_huge = plan_site(small, opt), plan_site(huge, opt)
    assert p_small.unplanned == () and p_huge.unplanned == ()
    assert validate_plan(huge, p_huge) == []
    # the huge floor's map holds 5 M cells; the planner only uses the cameras' windows
    assert p_huge.stats["map_cells"] > 4_000_000 and p_huge.stats["roi_cells"] < 0.01 * p_huge.stats["map_cells"]
    assert p_huge.stats["graph_nodes"] < 3 * p_huge.stats["roi_cells"]
    assert p_huge.moves_total == p_small.moves_total and len(p_huge.steps) == len(p_small.steps)


def test_cameras_far_apart_on_a_huge_floor_are_chained_along_a_corridor():
    cams = _cluster() + tuple(dataclasses.replace(c, name=c.name + "b") for c in _cluster((150.0, 90.0))[:2])
    site = Site(
        np.array([[0, 0], [1000, 0], [1000, 1000], [0, 1000]], float), np.zeros((0, 2, 2)), cams, Inventory(8, 2, 1, 1)
    )
    plan = plan_site(site, PlanOptions(predict=False, strategy="blocks"))
    assert plan.unplanned == () and validate_plan(site, plan) == []
    assert plan.stats["roi_cells"] < 0.02 * plan.stats["map_cells"]


# ----------------------------------------------------------------------------- fixed cameras (issue 11)
def test_all_extra_photos_plans_every_candidate_and_lists_them(room):
    site, plan = room
    every = plan_site(site, PlanOptions(all_extra_photos=True))
    assert validate_plan(site, every) == [] and every.moves_total == plan.moves_total
    names = [c.name for c in every.extra_photos]
    assert names and names == every.stats["extra_candidate_names"] == plan.stats["extra_candidate_names"]
    assert {c.name for c in plan.extra_photos} <= set(names)
    for c in every.extra_photos:  # each one a complete grid of at least 3 x 3 dots of its step
        assert c.is_extra and c.grid.rows >= 3 and c.grid.cols >= 3 and c.camera_name in every.steps[c.step].cameras


def test_close_loop_photographs_the_chain_end_from_a_first_step_camera_and_cuts_the_predicted_drift():
    """The sample site's route ends near where it began: a first-step camera revisited at the end ties the
    chain's ends (plan's predicted world error 15.9 -> 6.6 mm for 7 more moves, bench/fixed_links.py)."""
    from domino_grid.core.sim.demo import demo_site

    site = demo_site()
    plain = plan_site(site, PlanOptions(extra_photos=False))
    loop = plan_site(site, PlanOptions(close_loop=True))
    assert validate_plan(site, loop) == [] and loop.unplanned == ()
    last = len(loop.steps) - 1
    closing = [c for c in loop.extra_photos if c.step == last]
    assert len(closing) == 1 and closing[0].camera_name in loop.steps[0].cameras
    assert closing[0].name == f"{closing[0].camera_name}.s{last:02d}"
    assert sorted(c.name for c in loop.cameras) == sorted(c.name for c in plain.cameras)  # one main photo each
    assert plain.moves_total < loop.moves_total <= plain.moves_total + 12
    # a deterministic prediction of the plan (no noise): the closing photo more than halves it
    assert loop.stats["predicted_with_mm"] < 0.6 * loop.stats["predicted_without_mm"]
    d = json.loads(json.dumps(survey_skeleton(site, loop)))
    cam = closing[0].camera_name
    fixed = [c for c in d["cameras"] if c.get("camera_id") == cam]
    assert {c["name"] for c in fixed} >= {cam, closing[0].name} and all(c["fixed_pose"] for c in fixed)
    # the loop pays only with the closing camera's principal point fitted (docs/benchmarks/sample_site.md)
    assert loop.stats["loop_cameras"] == [cam] and "loop_cameras" not in plain.stats
    assert {c["name"] for c in d["cameras"] if c.get("fit_principal_point")} == {c["name"] for c in fixed}


def test_revisit_photographs_the_camera_again_in_the_last_step_with_one_main_photo_each(room):
    """Even a camera that the plain plan photographs last: the planner prefers a run that revisits it."""
    site, plan = room
    name = next(c.name for c in plan.cameras if c.step == len(plan.steps) - 1)
    again = plan_site(site, PlanOptions(revisit=(name,)))
    assert validate_plan(site, again) == []
    assert sorted(c.name for c in again.cameras) == sorted(c.name for c in plan.cameras)
    last = len(again.steps) - 1
    assert f"{name}.s{last:02d}" in {c.name for c in again.extra_photos}
    assert next(c.step for c in again.cameras if c.name == name) < last
