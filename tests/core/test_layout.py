"""Tile lattice geometry: continuity across adjoining tiles, snapping, floor/wall tests, templates."""

import struct

import numpy as np
import pytest

from domino_grid.core.plan.layout import (
    SHAPES,
    Lattice,
    build_lattice_map,
    dot_owners,
    dot_template_image,
    fill_region,
    placements_in_step,
    png_bytes_with_dpi,
    points_in_polygon,
    polygon_is_simple,
    segments_hit_boxes,
    snap_placement,
    tile_crosses_wall,
    tile_inside_floor,
    tiles_overlap,
    tiles_touch,
)
from domino_grid.core.sim.sample_site import sample_site
from domino_grid.core.target import DominoTarget, Placement

TARGET = DominoTarget()


def _lattice_residual(lat: Lattice, xy: np.ndarray) -> float:
    """Largest distance (in pitches) of points from the nearest lattice dot."""
    uv = lat.to_lattice(xy)
    return float(np.max(np.abs(uv - np.rint(uv))))


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0, -115.0])
@pytest.mark.parametrize("offset", [(2, 0), (0, 2), (1, 2), (2, -1), (-2, 1)])
def test_dots_of_adjoining_tiles_continue_the_lattice(yaw_deg, offset):
    lat = Lattice((1.3, -0.7), yaw_deg, TARGET)
    a = lat.placement("a", "dotted", 5, 7)
    b = lat.placement("b", "dotted", 5 + offset[0], 7 + offset[1])
    assert tiles_touch("full", 5, 7, "full", 5 + offset[0], 7 + offset[1])
    dots = np.vstack([a.dot_centres_world_m(TARGET), b.dot_centres_world_m(TARGET)])
    assert _lattice_residual(lat, dots) < 1e-9
    # the two tiles share an edge: the closest dots across the joint are one pitch apart
    da, db = a.dot_centres_world_m(TARGET), b.dot_centres_world_m(TARGET)
    gap = np.min(np.linalg.norm(da[:, None] - db[None], axis=2))
    side_by_side = abs(offset[1]) == 2
    assert gap == pytest.approx(TARGET.pitch_width_m if side_by_side else TARGET.pitch_length_m, abs=1e-9)
    assert not tiles_overlap("full", 5, 7, "full", 5 + offset[0], 7 + offset[1])


def test_dotted_tile_dots_are_the_lattice_dots_of_its_cells():
    lat = Lattice((0.255, 0.191), 0.0, TARGET)
    p = lat.placement("t", "dotted", 3, -2)
    expect = lat.dot_world_m(np.array([3, 4, 3, 4]), np.array([-2, -2, -1, -1]))
    got = p.dot_centres_world_m(TARGET)
    d = np.linalg.norm(got[:, None] - expect[None], axis=2)
    assert np.all(d.min(axis=1) < 1e-12)
    # with the default lattice a tile anchored at (0, 0) has its corner at the world origin
    assert lat.placement("o", "blank", 0, 0).corner_m == pytest.approx((0.0, 0.0), abs=1e-12)


def test_half_tiles_cover_one_cell_along_their_halved_side():
    lat = Lattice((0.0, 0.0), 0.0, TARGET)
    for kind, (w, h) in (("half_length", SHAPES["half_length"]), ("half_width", SHAPES["half_width"])):
        p = lat.placement("h", kind, 0, 0)
        L, W = TARGET.tile_size_m(kind)
        assert (L, W) == pytest.approx((w * TARGET.pitch_length_m, h * TARGET.pitch_width_m))
        assert len(p.dot_centres_world_m(TARGET)) == 0


def test_snap_placement_rounds_to_the_lattice_and_normalises_180_degrees():
    lat = Lattice((0.255, 0.191), 0.0, TARGET)
    ref = lat.placement("t", "dotted", 4, 6)
    nudged = Placement("t", "dotted", (ref.corner_m[0] + 0.03, ref.corner_m[1] - 0.02), 0.4)
    assert snap_placement(lat, nudged).corner_m == pytest.approx(ref.corner_m)
    # the same tile turned by 180 degrees about its opposite corner covers the same cells
    opp = (ref.corner_m[0] + TARGET.tile_length_m, ref.corner_m[1] + TARGET.tile_width_m)
    turned = Placement("t", "dotted", opp, 180.0)
    s = snap_placement(lat, turned)
    assert s.corner_m == pytest.approx(ref.corner_m) and s.yaw_deg == 0.0
    assert lat.anchor_of(turned) == (4, 6)
    with pytest.raises(ValueError, match="turned"):
        snap_placement(lat, Placement("t", "dotted", ref.corner_m, 90.0))
    with pytest.raises(ValueError, match="not on the lattice"):
        lat.anchor_of(Placement("t", "dotted", (ref.corner_m[0] + 0.2, ref.corner_m[1]), 0.0))


def test_points_in_concave_polygon_and_segment_box_test():
    L = np.array([[0, 0], [4, 0], [4, 1], [1, 1], [1, 3], [0, 3]], dtype=float)
    pts = np.array([[0.5, 0.5], [3.5, 0.5], [0.5, 2.5], [2.5, 2.0], [5, 0.5], [-0.1, 1]])
    assert points_in_polygon(pts, L).tolist() == [True, True, True, False, False, False]
    assert polygon_is_simple(L)
    assert not polygon_is_simple(np.array([[0, 0], [1, 1], [1, 0], [0, 1]], dtype=float))
    seg = np.array([[[0.0, 0.5], [2.0, 0.5]]])
    boxes = np.array([[0.5, 0.0, 1.0, 1.0], [0.5, 0.6, 1.0, 1.0], [2.1, 0.0, 3.0, 1.0], [0.5, 0.5, 1.0, 1.0]])
    # the last box has the segment on its edge: open boxes are not hit
    assert segments_hit_boxes(seg, boxes).tolist() == [True, False, False, False]


def test_lattice_map_agrees_with_per_tile_floor_and_wall_tests():
    site = sample_site()
    lat = site.lattice
    lm = build_lattice_map(site.floor_m, site.walls_m, lat)
    ni, nj = lm.shape
    kinds = {"full": "dotted", "half_length": "half_length", "half_width": "half_width"}
    mismatches = 0
    for shape, kind in kinds.items():
        for a in range(ni):
            for b in range(nj):
                p = lat.placement("x", kind, lm.i0 + a, lm.j0 + b)
                ok = tile_inside_floor(p, TARGET, site.floor_m) and not tile_crosses_wall(p, TARGET, site.walls_m)
                mismatches += ok != bool(lm.tile_ok[shape][a, b])
    assert mismatches == 0
    assert lm.tile_ok["full"].sum() > 500


def test_tiles_adjoin_through_a_doorway_but_not_across_a_wall():
    floor = np.array([[0, 0], [6, 0], [6, 4], [0, 4]], dtype=float)
    lat = Lattice((0.255, 0.191), 0.0, TARGET)
    x_wall = 0.51 * 6  # a wall along a cell boundary (x = 3.06) with a doorway y in [1.5, 2.7]
    walls = np.array([[[x_wall, 0.0], [x_wall, 1.5]], [[x_wall, 2.7], [x_wall, 4.0]]])
    lm = build_lattice_map(floor, walls, lat)
    # cells j = 4, 5 (y 1.53-2.29) are inside the doorway, j = 0 is not
    assert lm.tiles_adjoin("full", 4, 4, "full", 6, 4)
    assert not lm.tiles_adjoin("full", 4, 0, "full", 6, 0)
    # a tile straddling the wall line crosses it outside the doorway
    assert not lm.tile_fits("full", 5, 0)
    assert lm.tile_fits("full", 5, 4)


def test_fill_region_lays_non_overlapping_tiles_on_the_lattice():
    floor = np.array([[0, 0], [5.1, 0], [5.1, 3.82], [0, 3.82]], dtype=float)  # 10 x 10 cells
    lat = Lattice.for_floor(floor, TARGET)
    lm = build_lattice_map(floor, np.zeros((0, 2, 2)), lat)
    tiles = fill_region(lm)
    kinds = [p.kind for p in tiles]
    assert kinds.count("dotted") == 25 and len(tiles) == 25  # exactly 5 x 5 full tiles
    dots = np.vstack([p.dot_centres_world_m(TARGET) for p in tiles])
    assert len(dots) == 100 and _lattice_residual(lat, dots) < 1e-9
    assert len({tuple(np.round(d, 6)) for d in dots}) == 100
    # an odd region gets half tiles along its edges
    region = np.array([[0, 0], [3.06, 0], [3.06, 1.91], [0, 1.91]], dtype=float)  # 6 x 5 cells
    tiles = fill_region(lm, region)
    anchors = [(lat.anchor_of(p), p.kind) for p in tiles]
    cells = set()
    for (i, j), kind in anchors:
        w, h = SHAPES["full" if kind in ("dotted", "blank") else kind]
        new = {(i + x, j + y) for x in range(w) for y in range(h)}
        assert not (cells & new)
        cells |= new
    assert len(cells) == 30 and any(k == "half_width" for _, k in anchors)


def test_step_membership_and_dot_owners():
    lat = Lattice((0.255, 0.191), 0.0, TARGET)
    a = lat.placement("a", "dotted", 0, 0, steps=(0, 1))
    b = lat.placement("b", "dotted", 2, 0, steps=(1, 2))
    c = lat.placement("c", "blank", 4, 0, steps=(2,))
    assert [p.id for p in placements_in_step([a, b, c], 1)] == ["a", "b"]
    owners = dot_owners([a, b, c], TARGET, np.vstack([a.dot_centres_world_m(TARGET), b.dot_centres_world_m(TARGET)]))
    assert owners == [["a"]] * 4 + [["b"]] * 4


def test_dot_template_is_true_scale_and_records_its_dpi():
    import cv2

    dpi = 20.0
    img = dot_template_image(TARGET, dpi=dpi, margin_mm=40.0)
    px_per_mm = dpi / 25.4
    assert img.shape[1] == round((1020 + 80) * px_per_mm) and img.shape[0] == round((764 + 80) * px_per_mm)
    # white dot area inside the dark tile: 4 dots of 216 mm squared
    x0, y0 = int(round(40 * px_per_mm)), int(round(40 * px_per_mm))
    tile = img[img.shape[0] - y0 - int(764 * px_per_mm) : img.shape[0] - y0, x0 : x0 + int(1020 * px_per_mm)]
    white = np.mean(tile, axis=2) > 200
    expect = 4 * (216 * px_per_mm) ** 2
    assert abs(white.sum() - expect) / expect < 0.08
    data = png_bytes_with_dpi(img, dpi)
    k = data.index(b"pHYs")
    ppm_x, ppm_y, unit = struct.unpack(">IIB", data[k + 4 : k + 13])
    assert unit == 1 and ppm_x == ppm_y == round(dpi / 0.0254)
    back = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert back.shape == img.shape and np.array_equal(back, img)
