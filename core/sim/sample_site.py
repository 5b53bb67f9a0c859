"""Sample sites: the Olsen & Hoover 2001 Fig. 4 style site and generated sites for benchmarks.

:func:`sample_site` is two rooms and a hallway (11.5 x 14.5 m, Sec. 3) joined by three doorways
(Sec. 5: "Three doorways connect the areas"), 12 cameras mounted 2.5-2.9 m high looking obliquely
at the floor (Sec. 5: Sony XC-999 with 6.0 mm and 3.5 mm lenses, 640 x 480, here with 7.4 um
effective pixels), the paper's inventory (8 dotted tiles, two blank tiles cut in half) plus two
uncut blank tiles, and a floorplan image. Every camera of it can be planned.

:func:`grid_site` generates larger office floors (rooms on a grid, doorways, two to four cameras
per room) and :func:`compact_site` one room watched by overlapping cameras; both are for the
planning benchmark. All generators are deterministic (explicit seeds).
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

from ..plan.site import Floorplan, Inventory, Site, SiteCamera, save_site
from ..target import DominoTarget

if TYPE_CHECKING:
    from ..hints import PathLike

SAMPLE_PIXELS_PER_M = 40.0
SAMPLE_MARGIN_PX = 20

# (name, position_m, look_at_m, focal_length_mm): rooms A (x < 5.75, y > 3), B (x > 5.75, y > 3),
# hallway (y < 3). Tilts from the horizontal are 35-50 deg.
_SAMPLE_CAMERAS = (
    ("cam00", (0.30, 14.20, 2.80), (2.45, 11.75, 0.0), 6.0),
    ("cam01", (5.45, 3.30, 2.70), (3.40, 5.55, 0.0), 3.5),
    ("cam02", (0.30, 6.80, 2.80), (2.95, 8.10, 0.0), 6.0),
    ("cam03", (5.45, 14.20, 2.90), (3.45, 11.25, 0.0), 3.5),
    ("cam04", (11.20, 14.20, 2.80), (8.95, 11.85, 0.0), 6.0),
    ("cam05", (6.05, 3.30, 2.80), (8.30, 5.70, 0.0), 6.0),
    ("cam06", (11.20, 6.20, 2.70), (8.45, 7.85, 0.0), 6.0),
    ("cam07", (6.05, 12.60, 2.70), (8.70, 10.10, 0.0), 6.0),
    ("cam08", (0.20, 1.60, 2.60), (3.35, 1.45, 0.0), 6.0),
    ("cam09", (4.60, 2.80, 2.80), (6.55, 0.95, 0.0), 6.0),
    ("cam10", (11.30, 1.50, 2.80), (8.10, 1.55, 0.0), 6.0),
    ("cam11", (8.00, 2.80, 2.50), (5.80, 1.00, 0.0), 6.0),
)


def sample_walls_m() -> np.ndarray:
    """Wall segments of the sample site (outer walls, hallway wall with two doorways, room wall with one)."""
    W, H, hall, mid = 11.5, 14.5, 3.0, 5.75
    walls = [
        [[0, 0], [W, 0]],
        [[W, 0], [W, H]],
        [[W, H], [0, H]],
        [[0, H], [0, 0]],
        # hallway / rooms wall at y = 3 with doorways x in [1.9, 3.2] and [8.3, 9.6]
        [[0, hall], [1.9, hall]],
        [[3.2, hall], [8.3, hall]],
        [[9.6, hall], [W, hall]],
        # room A / room B wall at x = 5.75 with a doorway y in [9.0, 10.3]
        [[mid, hall], [mid, 9.0]],
        [[mid, 10.3], [mid, H]],
    ]
    return np.array(walls, dtype=float)


def sample_site(*, with_floorplan: bool = True) -> Site:
    """The sample site as a :class:`Site` (floorplan reference ``floorplan.png`` when asked)."""
    cams = tuple(
        SiteCamera(
            name=n,
            position_m=p,
            look_at_m=l,
            roll_deg=0.0,
            image_size_wh=(640, 480),
            pixel_size_mm=(0.0074, 0.0074),
            focal_length_mm=f,
        )
        for n, p, l, f in _SAMPLE_CAMERAS
    )
    floor = np.array([[0, 0], [11.5, 0], [11.5, 14.5], [0, 14.5]], dtype=float)
    fp = None
    if with_floorplan:
        fp = Floorplan(
            "floorplan.png",
            SAMPLE_PIXELS_PER_M,
            (float(SAMPLE_MARGIN_PX), float(SAMPLE_MARGIN_PX + 14.5 * SAMPLE_PIXELS_PER_M)),
        )
    return Site(
        floor_m=floor,
        walls_m=sample_walls_m(),
        cameras=cams,
        inventory=Inventory(dotted=8, blank=2, half_length=1, half_width=1),
        target=DominoTarget(),
        wall_height_m=3.0,
        floorplan=fp,
        name="Olsen & Hoover 2001 Fig. 4 style: two rooms and a hallway, 12 cameras",
    )


def draw_floorplan(
    site: Site, pixels_per_m: float | None = None, margin_px: int | None = None, *, cameras: bool = False
) -> np.ndarray:
    """A floorplan image (BGR uint8) of a site: floor, walls, room labels (and cameras when asked).

    With the site's ``floorplan`` info, its scale and origin are used, so world (x, y) lands on
    pixel (u0 + x ppm, v0 - y ppm).
    """
    import cv2

    ppm = pixels_per_m or (site.floorplan.pixels_per_m if site.floorplan else SAMPLE_PIXELS_PER_M)
    if site.floorplan is not None and pixels_per_m is None:
        u0, v0 = site.floorplan.origin_px
    else:
        m = SAMPLE_MARGIN_PX if margin_px is None else margin_px
        u0 = m - site.floor_m[:, 0].min() * ppm
        v0 = m + site.floor_m[:, 1].max() * ppm
    w = int(np.ceil(u0 + site.floor_m[:, 0].max() * ppm + (margin_px or SAMPLE_MARGIN_PX)))
    h = int(np.ceil(v0 - site.floor_m[:, 1].min() * ppm + (margin_px or SAMPLE_MARGIN_PX)))
    img = np.full((h, w, 3), 255, np.uint8)

    def px(xy):
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return np.column_stack([u0 + xy[:, 0] * ppm, v0 - xy[:, 1] * ppm]).round().astype(np.int32)

    cv2.fillPoly(img, [px(site.floor_m)], (235, 240, 245))
    cv2.polylines(img, [px(site.floor_m)], True, (150, 150, 150), 1)
    for a, b in site.walls_m:
        p = px([a, b])
        cv2.line(img, tuple(int(v) for v in p[0]), tuple(int(v) for v in p[1]), (0, 0, 0), 4)
    for c in site.cameras if cameras else ():
        p = px(c.position_m[:2])[0]
        q = px(
            np.array(c.position_m[:2])
            + 0.7
            * (np.array(c.look_at_m[:2]) - np.array(c.position_m[:2]))
            / max(np.hypot(*(np.subtract(c.look_at_m[:2], c.position_m[:2]))), 1e-9)
        )[0]
        cv2.arrowedLine(img, (int(p[0]), int(p[1])), (int(q[0]), int(q[1])), (40, 40, 200), 2, tipLength=0.3)
        cv2.circle(img, (int(p[0]), int(p[1])), 4, (40, 40, 200), -1)
        cv2.putText(
            img, c.name, (int(p[0]) + 5, int(p[1]) + 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA
        )
    cv2.putText(img, "1 m", (int(u0), int(h - 4)), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.line(img, (int(u0) + 30, h - 8), (int(u0 + 30 + ppm), h - 8), (0, 0, 0), 2)
    return img


def write_sample_site(out_dir: PathLike) -> str:
    """Write the sample site (``site.json`` and ``floorplan.png``) into ``out_dir``; returns site.json's path."""
    from ..io.images import write_png

    out_dir = os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    site = sample_site()
    img = draw_floorplan(site)
    write_png(os.path.join(out_dir, "floorplan.png"), img)
    return save_site(site, os.path.join(out_dir, "site.json"))


# ----------------------------------------------------------------------------- generated sites
def _camera_looking(name: str, pos, look, f_mm: float) -> SiteCamera:
    return SiteCamera(
        name=name,
        position_m=(float(pos[0]), float(pos[1]), float(pos[2])),
        look_at_m=(float(look[0]), float(look[1]), float(look[2])),
        image_size_wh=(640, 480),
        pixel_size_mm=(0.0074, 0.0074),
        focal_length_mm=f_mm,
    )


def grid_site(
    n_x: int,
    n_y: int,
    *,
    room_m: tuple[float, float] = (6.0, 6.0),
    cameras_per_room: int = 2,
    door_m: float = 1.3,
    seed: int = 0,
    inventory: Inventory | None = None,
) -> Site:
    """An office floor of ``n_x`` x ``n_y`` rooms with doorways between neighbours and oblique cameras.

    Each room gets ``cameras_per_room`` (1-4) cameras in its corners, 2.5-2.9 m high, looking at
    a point 2.3-3.3 m away towards the room centre (tilts ~40-50 deg from the horizontal), with
    6 mm lenses. Doorways (``door_m`` wide) join every pair of neighbouring rooms at a random
    position along the shared wall.
    """
    rng = np.random.default_rng(seed)
    rw, rh = room_m
    W, H = n_x * rw, n_y * rh
    walls = [[[0, 0], [W, 0]], [[W, 0], [W, H]], [[W, H], [0, H]], [[0, H], [0, 0]]]
    for ix in range(1, n_x):
        x = ix * rw
        for iy in range(n_y):
            y0, y1 = iy * rh, (iy + 1) * rh
            d = rng.uniform(y0 + 0.6, y1 - 0.6 - door_m)
            walls += [[[x, y0], [x, d]], [[x, d + door_m], [x, y1]]]
    for iy in range(1, n_y):
        y = iy * rh
        for ix in range(n_x):
            x0, x1 = ix * rw, (ix + 1) * rw
            d = rng.uniform(x0 + 0.6, x1 - 0.6 - door_m)
            walls += [[[x0, y], [d, y]], [[d + door_m, y], [x1, y]]]
    cams = []
    corners = (
        ((0.3, 0.3), (1, 1)),
        ((rw - 0.3, rh - 0.3), (-1, -1)),
        ((rw - 0.3, 0.3), (-1, 1)),
        ((0.3, rh - 0.3), (1, -1)),
    )
    k = 0
    for iy in range(n_y):
        for ix in range(n_x):
            for q in range(cameras_per_room):
                (cx, cy), (sx, sy) = corners[q % 4]
                h = rng.uniform(2.5, 2.9)
                dist = rng.uniform(2.3, 3.3)
                ang = np.radians(45.0 + rng.uniform(-12, 12))
                pos = (ix * rw + cx, iy * rh + cy, h)
                look = (pos[0] + sx * dist * np.cos(ang), pos[1] + sy * dist * np.sin(ang), 0.0)
                cams.append(_camera_looking(f"cam{k:03d}", pos, look, 6.0))
                k += 1
    floor = np.array([[0, 0], [W, 0], [W, H], [0, H]], dtype=float)
    return Site(
        floor_m=floor,
        walls_m=np.array(walls, dtype=float),
        cameras=tuple(cams),
        inventory=inventory or Inventory(dotted=8, blank=2, half_length=1, half_width=1),
        wall_height_m=3.0,
        name=f"generated {n_x}x{n_y} rooms, {len(cams)} cameras (seed {seed})",
    )


def compact_site(n_cameras: int = 6, *, seed: int = 0, inventory: Inventory | None = None) -> Site:
    """One 8 x 6 m room watched by ``n_cameras`` cameras on its walls whose views overlap.

    Cameras sit on the walls at 2.6-2.9 m, 4.5-5.5 m from the room centre, and look at points
    within 0.6 m of it (3.5 mm lenses, tilts about 30-35 deg from the horizontal), so most views
    share a central floor area.
    """
    rng = np.random.default_rng(seed)
    W, H = 8.0, 6.0
    centre = np.array([W / 2, H / 2])
    cams = []
    for k in range(n_cameras):
        a = 2 * np.pi * k / n_cameras + rng.uniform(-0.15, 0.15)
        d = np.array([np.cos(a), np.sin(a)])
        # walk from the centre to the wall along d
        t = min((W / 2 - 0.2) / max(abs(d[0]), 1e-9), (H / 2 - 0.2) / max(abs(d[1]), 1e-9))
        pos = centre + t * d
        look = centre + rng.uniform(-0.6, 0.6, 2)
        cams.append(
            _camera_looking(f"cam{k:02d}", (pos[0], pos[1], rng.uniform(2.6, 2.9)), (look[0], look[1], 0.0), 3.5)
        )
    walls = [[[0, 0], [W, 0]], [[W, 0], [W, H]], [[W, H], [0, H]], [[0, H], [0, 0]]]
    return Site(
        floor_m=np.array([[0, 0], [W, 0], [W, H], [0, H]], dtype=float),
        walls_m=np.array(walls, float),
        cameras=tuple(cams),
        inventory=inventory or Inventory(dotted=8, blank=2, half_length=1, half_width=1),
        wall_height_m=3.0,
        name=f"compact room, {n_cameras} overlapping cameras (seed {seed})",
    )
