"""Sites whose camera views overlap, and very large floors, for the planning benchmark and tests.

Olsen & Hoover's sample site (:func:`core.sim.sample_site.sample_site`) has views that barely
overlap; these are the other common case, where several cameras watch the same floor:

- :func:`hall_site`: a 15 x 11 m hall with a square pillar in the middle, cameras on all four walls.
- :func:`l_corridor_site`: an L-shaped corridor (12 m and 10 m legs, 3 m wide) whose cameras look in
  pairs at the same doorways, from both sides.
- :func:`t_junction_site`: a T junction of 3 m corridors with doorways along them, two cameras per
  doorway and two on the junction.
- :func:`l_corridor_even_site`, :func:`t_junction_even_site`: the same corridors with their cameras
  spread evenly along them, as a new user would mount them (issue 15's held-out sites).
- :func:`room_site`: a 4-wall room, two cameras on each wall looking into the room.
- :func:`large_floor_site`: a big empty floor (e.g. 1 km x 1 km) with a few clusters of cameras: what
  a plan costs should depend on what the cameras see, not on the floor's area.

Every generator is deterministic (explicit seed); cameras are 640 x 480 with 7.4 um pixels and 3.5 or
6 mm lenses (:data:`core.plan.presets.PRESETS`), 2.6-3.2 m high, looking obliquely at the floor.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..plan.site import Inventory, Site, SiteCamera

#: The inventory of the planning sites: the sample site's (8 dotted, 2 blank, two halves).
DEFAULT_PLANNING_INVENTORY = Inventory(dotted=8, blank=2, half_length=1, half_width=1)


def _cam(name: str, pos, look, f_mm: float) -> SiteCamera:
    return SiteCamera(
        name=name,
        position_m=(float(pos[0]), float(pos[1]), float(pos[2])),
        look_at_m=(float(look[0]), float(look[1]), 0.0),
        image_size_wh=(640, 480),
        pixel_size_mm=(0.0074, 0.0074),
        focal_length_mm=f_mm,
    )


def _outline_walls(poly) -> list:
    p = np.asarray(poly, dtype=float)
    return [[p[k].tolist(), p[(k + 1) % len(p)].tolist()] for k in range(len(p))]


def _wall_with_doors(a, b, doors_m) -> list:
    """Segments of the wall a -> b with gaps ``doors_m`` [(start, end), ...] in metres along it."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    L = float(np.linalg.norm(b - a))
    d = (b - a) / L
    out, s = [], 0.0
    for lo, hi in sorted(doors_m):
        if lo > s:
            out.append([(a + s * d).tolist(), (a + lo * d).tolist()])
        s = hi
    if s < L:
        out.append([(a + s * d).tolist(), b.tolist()])
    return out


def hall_site(seed: int = 0, *, n_cameras: int = 9, inventory: Inventory | None = None) -> Site:
    """A 15 x 11 m hall with a 0.8 m square pillar at its centre, ``n_cameras`` on the four walls.

    Cameras are spread around the walls (about as many per metre of wall on every side), 2.8-3.2 m
    high, 0.2 m off the wall, looking 3.5-5 m into the hall (3.5 mm lenses, every third one 6 mm).
    """
    rng = np.random.default_rng(seed)
    W, H = 15.0, 11.0
    floor = np.array([[0, 0], [W, 0], [W, H], [0, H]], dtype=float)
    cx, cy, s = W / 2, H / 2, 0.4
    pillar = [[cx - s, cy - s], [cx + s, cy - s], [cx + s, cy + s], [cx - s, cy + s]]
    walls = _outline_walls(floor) + _outline_walls(pillar)
    per = 2 * (W + H) / n_cameras
    cams = []
    for k in range(n_cameras):
        t = (k + 0.5) * per + rng.uniform(-0.2, 0.2) * per
        # walk the perimeter counter-clockwise from (0, 0)
        if t < W:
            pos, inward = (t, 0.2), (0.0, 1.0)
        elif t < W + H:
            pos, inward = (W - 0.2, t - W), (-1.0, 0.0)
        elif t < 2 * W + H:
            pos, inward = (W - (t - W - H), H - 0.2), (0.0, -1.0)
        else:
            pos, inward = (0.2, H - (t - 2 * W - H)), (1.0, 0.0)
        pos = np.clip(pos, 0.2, [W - 0.2, H - 0.2])
        ang = np.arctan2(inward[1], inward[0]) + np.radians(rng.uniform(-35, 35))
        dist = rng.uniform(3.5, 5.0)
        look = pos + dist * np.array([np.cos(ang), np.sin(ang)])
        look = np.clip(look, 0.5, [W - 0.5, H - 0.5])
        f = 6.0 if k % 3 == 2 else 3.5
        cams.append(_cam(f"cam{k:02d}", (pos[0], pos[1], rng.uniform(2.8, 3.2)), look, f))
    return Site(
        floor_m=floor,
        walls_m=np.array(walls, dtype=float),
        cameras=tuple(cams),
        inventory=inventory or DEFAULT_PLANNING_INVENTORY,
        wall_height_m=3.5,
        name=f"hall 15 x 11 m with a pillar, {n_cameras} cameras on all four walls (seed {seed})",
    )


def l_corridor_site(seed: int = 0, *, inventory: Inventory | None = None) -> Site:
    """An L-shaped corridor, 3 m wide, legs of 12 m (along x) and 10 m (along y), 6 cameras.

    Two doorways lead off the corridor (to rooms that are not part of the floor), one on each leg,
    and the corner: each is watched by two cameras from both sides (6 mm lenses along the legs,
    3.5 mm on the corner).
    """
    rng = np.random.default_rng(seed)
    floor = np.array([[0, 0], [12, 0], [12, 10], [9, 10], [9, 3], [0, 3]], dtype=float)
    walls = _wall_with_doors([0, 3], [9, 3], [(4.0, 5.2)])  # doorway on the long leg's north wall
    walls += _wall_with_doors([12, 0], [12, 10], [(6.0, 7.2)])  # doorway on the short leg's east wall
    walls += [[[0, 0], [12, 0]], [[12, 10], [9, 10]], [[9, 10], [9, 3]], [[0, 3], [0, 0]]]
    j = lambda s=0.3: rng.uniform(-s, s)  # noqa: E731 (a small jitter)
    cams = [
        # doorway on the long leg (x 4-5.2 at y = 3): from the west end and from the corner side
        _cam("cam00", (0.3, 1.5 + j(), 2.8), (4.2 + j(), 1.6 + j()), 6.0),
        _cam("cam01", (8.7, 0.3, 2.8), (5.0 + j(), 1.7 + j()), 6.0),
        # the corner, from its two legs
        _cam("cam02", (5.5, 2.7, 3.0), (9.8 + j(), 1.4 + j()), 3.5),
        _cam("cam03", (10.5 + j(), 6.0, 3.0), (10.4 + j(), 1.8 + j()), 3.5),
        # doorway on the short leg (y 6-7.2 at x = 12): from the corner and from the north end
        _cam("cam04", (9.3, 3.3, 2.8), (10.8 + j(), 6.4 + j()), 6.0),
        _cam("cam05", (10.5, 9.7, 2.8), (10.7 + j(), 6.6 + j()), 6.0),
    ]
    return Site(
        floor_m=floor,
        walls_m=np.array(walls, dtype=float),
        cameras=tuple(cams),
        inventory=inventory or DEFAULT_PLANNING_INVENTORY,
        wall_height_m=3.0,
        name=f"L-shaped corridor, 12 m and 10 m legs, 6 cameras on shared doorways (seed {seed})",
    )


def t_junction_site(seed: int = 0, *, inventory: Inventory | None = None) -> Site:
    """A T junction of 3 m corridors (a 21 m cross corridor, a 9 m stem), doorways, 12 cameras.

    Five doorways open off the corridors (to rooms outside the floor); each is watched by two
    cameras from either side along the corridor, and the junction by two more (6 mm lenses along
    the corridors, 3.5 mm on the junction).
    """
    rng = np.random.default_rng(seed)
    # cross corridor y in [9, 12], x in [0, 21]; stem x in [9, 12], y in [0, 9]
    floor = np.array([[0, 9], [9, 9], [9, 0], [12, 0], [12, 9], [21, 9], [21, 12], [0, 12]], dtype=float)
    doors = {
        "north": [(3.0, 4.2), (15.5, 16.7)],
        "south_w": [(3.5, 4.7)],
        "south_e": [(5.0, 6.2)],
        "stem_w": [(3.0, 4.2)],
    }
    walls = _wall_with_doors([0, 12], [21, 12], doors["north"])
    walls += _wall_with_doors([0, 9], [9, 9], doors["south_w"])
    walls += _wall_with_doors([12, 9], [21, 9], doors["south_e"])
    walls += _wall_with_doors([9, 0], [9, 9], doors["stem_w"])
    walls += [[[21, 9], [21, 12]], [[0, 12], [0, 9]], [[9, 0], [12, 0]], [[12, 0], [12, 9]]]
    j = lambda s=0.3: rng.uniform(-s, s)  # noqa: E731
    spots = [  # doorway floor spots and the two camera positions watching each (x, y, z)
        ((3.6, 11.0), (0.3, 10.5), (7.5, 9.3)),  # north door 1
        ((16.1, 11.0), (12.5, 11.7), (20.7, 10.5)),  # north door 2
        ((4.1, 10.0), (0.3, 11.5), (8.7, 11.7)),  # south-west door
        ((17.6, 10.0), (13.5, 9.3), (20.7, 11.5)),  # south-east door
        ((10.0, 3.6), (11.7, 0.3), (11.7, 8.0)),  # stem door
    ]
    cams = []
    for k, (spot, a, b) in enumerate(spots):
        for q, pos in enumerate((a, b)):
            look = (spot[0] + j(), spot[1] + j())
            cams.append(_cam(f"cam{2 * k + q:02d}", (pos[0], pos[1], 2.8 + j(0.1)), look, 6.0))
    cams.append(_cam("cam10", (9.3, 11.7, 3.0), (10.6 + j(), 9.5 + j()), 3.5))
    cams.append(_cam("cam11", (11.7, 6.0, 3.0), (10.4 + j(), 10.0 + j()), 3.5))
    return Site(
        floor_m=floor,
        walls_m=np.array(walls, dtype=float),
        cameras=tuple(cams),
        inventory=inventory or DEFAULT_PLANNING_INVENTORY,
        wall_height_m=3.0,
        name=f"T junction of 3 m corridors, 5 doorways, 12 cameras (seed {seed})",
    )


def _along_path(path, s_m: float):
    """(point, unit direction) at arc length ``s_m`` along the polyline ``path`` (clamped to its ends)."""
    P = np.asarray(path, float)
    seg = np.diff(P, axis=0)
    L = np.linalg.norm(seg, axis=1)
    s = float(np.clip(s_m, 0.0, L.sum()))
    for k in range(len(L)):
        if s <= L[k] or k == len(L) - 1:
            d = seg[k] / L[k]
            return P[k] + min(s, L[k]) * d, d
        s -= L[k]
    raise AssertionError("unreachable")


def _cameras_along(paths, n_per_path, rng, *, ahead_m=(2.5, 3.5), side_m=1.2, f_mm=3.5, first=0) -> list:
    """Cameras spread evenly along corridor centre lines, as a new user would mount them: on
    alternating side walls (``side_m`` off the centre line), 2.8-3.0 m high, each looking at the
    centre line ``ahead_m`` further on (the last of a path looks back)."""
    cams: list[SiteCamera] = []
    for path, n in zip(paths, n_per_path):
        total = float(np.sum(np.linalg.norm(np.diff(np.asarray(path, float), axis=0), axis=1)))
        for q in range(n):
            s = (q + 0.5) * total / n + rng.uniform(-0.3, 0.3)
            p, d = _along_path(path, s)
            side = np.array([-d[1], d[0]]) * (side_m if (len(cams) % 2) == 0 else -side_m)
            ahead = rng.uniform(*ahead_m) * (1.0 if s + ahead_m[1] <= total else -1.0)
            look, _ = _along_path(path, s + ahead)
            look = look + rng.uniform(-0.3, 0.3, 2)
            pos = (p[0] + side[0], p[1] + side[1], rng.uniform(2.8, 3.0))
            cams.append(_cam(f"cam{first + len(cams):02d}", pos, look, f_mm))
    return cams


def l_corridor_even_site(seed: int = 0, *, inventory: Inventory | None = None) -> Site:
    """The L corridor of :func:`l_corridor_site` (12 m and 10 m legs, 3 m wide, two doorways) with
    its 6 cameras spread evenly along it as a new user would mount them (issue 15's held-out
    site): every 3.2 m or so on alternating side walls, each looking 2.5-3.5 m ahead along the
    corridor (3.5 mm lenses), so consecutive views overlap along the corridor."""
    rng = np.random.default_rng(seed)
    base = l_corridor_site(seed, inventory=inventory)
    cams = _cameras_along([[(0.0, 1.5), (10.5, 1.5), (10.5, 10.0)]], [6], rng)
    return dataclasses.replace(
        base,
        cameras=tuple(cams),
        name=f"L-shaped corridor, 12 m and 10 m legs, 6 cameras spread along it (seed {seed})",
    )


def t_junction_even_site(seed: int = 0, *, inventory: Inventory | None = None) -> Site:
    """The T junction of :func:`t_junction_site` (3 m corridors, 21 m across, a 9 m stem, five
    doorways) with 12 cameras spread evenly along the corridors as a new user would mount them
    (issue 15's held-out site): 4 along each arm of the cross corridor and 4 along the stem, on
    alternating side walls, each looking 2.5-3.5 m ahead (3.5 mm lenses)."""
    rng = np.random.default_rng(seed)
    base = t_junction_site(seed, inventory=inventory)
    paths = [[(0.0, 10.5), (10.5, 10.5)], [(21.0, 10.5), (10.5, 10.5)], [(10.5, 0.0), (10.5, 10.5)]]
    cams = _cameras_along(paths, [4, 4, 4], rng)
    return dataclasses.replace(
        base,
        cameras=tuple(cams),
        name=f"T junction of 3 m corridors, 5 doorways, 12 cameras spread along them (seed {seed})",
    )


def room_site(seed: int = 0, *, size_m: tuple[float, float] = (10.0, 8.0), inventory: Inventory | None = None) -> Site:
    """A 4-wall room (default 10 x 8 m) with two cameras on each wall looking into the room (8 cameras).

    Cameras at a third and two thirds of each wall, 2.7-3.0 m high, looking 3-4.5 m inwards within
    30 degrees of the wall's normal (3.5 mm lenses).
    """
    rng = np.random.default_rng(seed)
    W, H = size_m
    floor = np.array([[0, 0], [W, 0], [W, H], [0, H]], dtype=float)
    cams = []
    k = 0
    for a, b in _outline_walls(floor):  # counter-clockwise: the inward normal is the edge turned left
        a, b = np.asarray(a), np.asarray(b)
        L = float(np.linalg.norm(b - a))
        d = (b - a) / L
        n = np.array([-d[1], d[0]])
        for frac in (1 / 3, 2 / 3):
            pos = a + (frac * L + rng.uniform(-0.4, 0.4)) * d + 0.2 * n
            ang = np.arctan2(n[1], n[0]) + np.radians(rng.uniform(-30, 30))
            look = pos + rng.uniform(3.0, 4.5) * np.array([np.cos(ang), np.sin(ang)])
            look = np.clip(look, 0.4, [W - 0.4, H - 0.4])
            cams.append(_cam(f"cam{k:02d}", (pos[0], pos[1], rng.uniform(2.7, 3.0)), look, 3.5))
            k += 1
    return Site(
        floor_m=floor,
        walls_m=np.array(_outline_walls(floor), dtype=float),
        cameras=tuple(cams),
        inventory=inventory or DEFAULT_PLANNING_INVENTORY,
        wall_height_m=3.0,
        name=f"room {W:g} x {H:g} m, 8 cameras, two on each wall (seed {seed})",
    )


def large_floor_site(
    n_cameras: int = 5,
    *,
    size_m: float = 1000.0,
    seed: int = 0,
    cameras_per_cluster: int = 5,
    inventory: Inventory | None = None,
) -> Site:
    """A square empty floor ``size_m`` wide with cameras in clusters spread over it.

    Each cluster is a ring of up to ``cameras_per_cluster`` cameras 4-5 m around a point, 2.8 m
    high, looking near that point (6 mm lenses): a car park or warehouse where the cameras watch a
    few spots of a huge floor. Clusters lie on a jittered grid over the floor.
    """
    rng = np.random.default_rng(seed)
    n_cl = max(1, int(np.ceil(n_cameras / cameras_per_cluster)))
    side = int(np.ceil(np.sqrt(n_cl)))
    cell = size_m / side
    cams: list[SiteCamera] = []
    for q in range(n_cl):
        gx, gy = q % side, q // side
        c = np.array([(gx + 0.5) * cell, (gy + 0.5) * cell]) + rng.uniform(-0.2, 0.2, 2) * cell
        c = np.clip(c, 10.0, size_m - 10.0)
        n_here = min(cameras_per_cluster, n_cameras - len(cams))
        for k in range(n_here):
            a = 2 * np.pi * k / n_here + rng.uniform(-0.3, 0.3)
            pos = c + rng.uniform(4.0, 5.0) * np.array([np.cos(a), np.sin(a)])
            look = c + rng.uniform(-0.8, 0.8, 2)
            cams.append(_cam(f"cam{len(cams):03d}", (pos[0], pos[1], 2.8), look, 6.0))
    floor = np.array([[0, 0], [size_m, 0], [size_m, size_m], [0, size_m]], dtype=float)
    return Site(
        floor_m=floor,
        walls_m=np.zeros((0, 2, 2)),
        cameras=tuple(cams),
        inventory=inventory or DEFAULT_PLANNING_INVENTORY,
        wall_height_m=3.0,
        name=f"empty floor {size_m:g} x {size_m:g} m, {n_cameras} cameras in clusters (seed {seed})",
    )
