"""Checking a plan against every rule from its placements alone (:func:`validate_plan`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ...target import TILE_KINDS, Placement
from ..layout import KIND_SHAPE, build_lattice_map, tile_crosses_wall, tile_inside_floor, tiles_overlap
from .options import PlanOptions
from .result import Plan
from .roi import placements_roi
from .visibility import classify_dots

if TYPE_CHECKING:
    from ...plan.site import Site


# ----------------------------------------------------------------------------- validation
def validate_plan(site: Site, plan: Plan, options: PlanOptions = PlanOptions()) -> list[str]:
    """Check a plan against every rule, from its placements alone; returns problems (empty: valid).

    Rules: placements on the lattice, inside the floor, crossing no wall, not overlapping within a
    step; per-step counts within the inventory; each placement lies in consecutive steps; each step
    after the first keeps a placement of the previous one and every new placement touches a kept
    or earlier-laid one of its step (and its ``adjoins`` touch it); each photo's grid has >= 3 x 3
    dots, every grid dot lies on exactly one dotted placement of its step, every grid dot images
    fully and no other dot of the step is seen (:func:`classify_dots`); extra photos
    (``<camera>.sNN``) obey the same rules and are listed in their step's ``cameras``; no tile is
    lifted and another of its kind laid at the same pose within one step.
    """
    problems = []
    target = site.target
    lat = plan.lattice
    inv = site.inventory.as_dict()
    lmap = build_lattice_map(site.floor_m, site.walls_m, lat, placements_roi(plan.placements, lat, site.floor_m))
    by_id = {p.id: p for p in plan.placements}
    anchors = {}
    for p in plan.placements:
        try:
            anchors[p.id] = lat.anchor_of(p)
        except ValueError as exc:
            problems.append(str(exc))
            continue
        if not tile_inside_floor(p, target, site.floor_m):
            problems.append(f"{p.id} is not inside the floor")
        if tile_crosses_wall(p, target, site.walls_m):
            problems.append(f"{p.id} crosses a wall")
        if list(p.steps) != list(range(p.steps[0], p.steps[-1] + 1)) if p.steps else True:
            problems.append(f"{p.id} does not lie in consecutive steps: {p.steps}")

    def touch(p: Placement, q: Placement) -> bool:
        (ia, ja), (ib, jb) = anchors[p.id], anchors[q.id]
        return lmap.tiles_adjoin(KIND_SHAPE[p.kind], ia, ja, KIND_SHAPE[q.kind], ib, jb)

    for k, st in enumerate(plan.steps):
        if st.step != k:
            problems.append(f"step {k} is numbered {st.step}")
        ps = [by_id[i] for i in st.placements]
        for p in ps:
            if k not in p.steps:
                problems.append(f"step {k} lists {p.id} whose steps are {p.steps}")
        counts = {kd: sum(1 for p in ps if p.kind == kd) for kd in TILE_KINDS}
        for kd in TILE_KINDS:
            if counts[kd] > inv[kd]:
                problems.append(f"step {k} has {counts[kd]} {kd} tiles; the inventory has {inv[kd]}")
        for x in range(len(ps)):
            for y in range(x + 1, len(ps)):
                if ps[x].id in anchors and ps[y].id in anchors:
                    (ia, ja), (ib, jb) = anchors[ps[x].id], anchors[ps[y].id]
                    if tiles_overlap(KIND_SHAPE[ps[x].kind], ia, ja, KIND_SHAPE[ps[y].kind], ib, jb):
                        problems.append(f"step {k}: {ps[x].id} and {ps[y].id} overlap")
        prev = set(plan.steps[k - 1].placements) if k else set()
        new_ids = [m[0] for m in st.moves]
        if set(new_ids) != set(st.placements) - prev:
            problems.append(f"step {k}: moves {sorted(new_ids)} differ from the newly laid placements")
        if k and not (set(st.placements) & prev):
            problems.append(f"step {k} keeps no placement of step {k - 1}")
        have = [by_id[i] for i in st.placements if i in prev]
        for pid, src in st.moves:
            p = by_id[pid]
            for q in prev - set(st.placements):
                o = by_id[q]
                if o.kind == p.kind and q in anchors and pid in anchors and anchors[q] == anchors[pid]:
                    problems.append(f"step {k}: {q} is lifted and {pid} laid at the same pose (a pointless move)")
            p = by_id[pid]
            if (k or have) and not any(touch(p, q) for q in have):
                problems.append(f"step {k}: {pid} touches no kept or earlier-laid placement")
            for a in p.adjoins:
                if a not in by_id or not touch(p, by_id[a]):
                    problems.append(f"{pid} adjoins {a} but does not touch it")
            if src is not None and (src not in prev or src in st.placements or by_id[src].kind != p.kind):
                problems.append(f"step {k}: {pid} comes from {src}, which was not lifted in this step or differs")
            have.append(p)
        # photos
        dots = [(p.id, xy) for p in ps for xy in p.dot_centres_world_m(target)]
        photos = {c.camera_name: c for c in plan.step_photos(k)}
        for name in st.cameras:
            pc = photos.get(name)
            if pc is None:
                problems.append(f"camera {name} of step {k} has no planned grid for that step")
                continue
            if pc.grid.rows < options.min_rows or pc.grid.cols < options.min_cols:
                problems.append(f"{name}: grid {pc.grid.rows}x{pc.grid.cols} is smaller than 3x3")
            gxy = pc.grid.points_world_m()[:, :2]
            for q, xy in enumerate(gxy):
                owners = [p.id for p in ps if p.kind == "dotted" and p.contains_xy(target, xy[None])[0]]
                if len(owners) != 1:
                    problems.append(f"{name}: grid dot {q} lies on {len(owners)} dotted placements")
            cam = site.camera(name).to_camera()
            if dots:
                dxy = np.array([d[1] for d in dots])
                margin_px, stray_margin_px = options.margins_px(cam)
                full, seen, _ = classify_dots(
                    cam,
                    dxy,
                    yaw_deg=lat.yaw_deg,
                    dot_size_m=target.dot_size_m,
                    walls_m=site.walls_m,
                    wall_height_m=site.wall_height_m,
                    margin_px=margin_px,
                    stray_margin_px=stray_margin_px,
                    min_dot_px=options.min_dot_px,
                    samples_per_dot=options.samples_per_dot,
                )
                in_grid = np.zeros(len(dxy), bool)
                for xy in gxy:
                    dd = np.linalg.norm(dxy - xy, axis=1)
                    j = int(np.argmin(dd))
                    if dd[j] < 1e-6:
                        in_grid[j] = True
                if int(in_grid.sum()) != len(gxy):
                    problems.append(f"{name}: {len(gxy) - int(in_grid.sum())} grid dots have no dot on the floor")
                if np.any(in_grid & ~full):
                    problems.append(f"{name}: {int(np.sum(in_grid & ~full))} grid dots are not fully in view")
                if np.any(~in_grid & seen):
                    problems.append(f"{name}: {int(np.sum(~in_grid & seen))} stray dots in view")
    planned = [c.name for c in plan.cameras]
    if len(set(planned)) != len(planned):
        problems.append("a camera is planned twice")
    names = [c.name for c in plan.photos]
    if len(set(names)) != len(names):
        problems.append("two planned photos have the same name")
    for c in plan.photos:
        if _step_exists(c.step, plan) and c.camera_name not in plan.steps[c.step].cameras:
            problems.append(f"photo {c.name} is not listed in step {c.step}'s cameras")
    if plan.moves_total != sum(len(s.moves) for s in plan.steps):
        problems.append("moves_total differs from the moves listed")
    return problems


def _step_exists(step: int, plan: Plan) -> bool:
    return 0 <= step < len(plan.steps)
