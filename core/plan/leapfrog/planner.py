"""The leapfrog planner: :func:`plan_site` (see the package docstring for the model)."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from ...progress import ProgressFn, call
from ...target import GridSpec
from ..layout import KIND_SHAPE, SHAPE_NAMES, Lattice, LatticeMap, build_lattice_map
from .candidates import GridCandidate, _grid_quality, grid_candidates
from .graph import TileGraph, _shortest
from .options import _BIG, PlanOptions
from .ordering import _tsp_paths, _walking_distances
from .result import Plan, PlannedCamera, PlanStep
from .transitions import _Planner
from .visibility import CameraView, analyse_view, joint_view


# ----------------------------------------------------------------------------- public entry
def _reason_for(view: CameraView, n_cands: int, dotted: int) -> str:
    st = view.stats
    if st["in_image"] == 0:
        return "its view shows no floor where tiles can lie (check where it is aimed and the floor outline)"
    if st["occluded"] >= 0.8 * st["in_image"]:
        return "the view is blocked by a wall: move or re-aim the camera so it sees open floor"
    if st["small"] >= 0.8 * st["in_image"]:
        return "dots would image too small to find (< min_dot_px): use a longer lens or aim it closer"
    if dotted < 4:
        return f"a 3x3 dot grid needs 4 dotted tiles; the inventory has {dotted}"
    return "no 3x3 dot grid fits its view inside the floor (away from walls and doorways, fully in the image)"


def plan_site(site, options: PlanOptions = PlanOptions(), progress: ProgressFn | None = None) -> Plan:
    """Plan the leapfrog deployment of a :class:`core.plan.site.Site` (see the module docstring).

    Args:
        site: the site (cameras, floor, walls, inventory, target, lattice).
        options: planning options.
        progress: optional progress callback.

    Returns:
        A :class:`Plan`; cameras that cannot be planned are listed in ``unplanned`` with a reason
        (when none can be planned, the plan has no steps).
    """
    t0 = time.perf_counter()
    lattice = site.lattice
    lmap = build_lattice_map(site.floor_m, site.walls_m, lattice)
    inv = site.inventory.as_dict()
    avail = tuple(s for s in SHAPE_NAMES if sum(n for k, n in inv.items() if KIND_SHAPE[k] == s) > 0)
    graph = TileGraph(lmap, avail)
    views, cands, unplanned = {}, {}, []
    n_cam = len(site.cameras)
    for k, sc in enumerate(site.cameras):
        call(progress, k, 2 * n_cam, f"analysing {sc.name}")
        v = analyse_view(sc.name, sc.to_camera(), lmap, site.walls_m, site.wall_height_m, options)
        views[sc.name] = v
        cs = grid_candidates(v, lmap, inv["dotted"], options, graph)
        if cs:
            cands[sc.name] = cs
        else:
            unplanned.append((sc.name, _reason_for(v, 0, inv["dotted"])))
    t_analyse = time.perf_counter() - t0
    # keep the tile-graph component holding most plannable cameras (others cannot be tied to it)
    comp_of = {n: int(graph.comp[graph.nid("full", *c[0].tiles[0])]) for n, c in cands.items()}
    if comp_of:
        counts = np.bincount(list(comp_of.values()))
        main = int(np.argmax(counts))
        for n in list(cands):
            if comp_of[n] != main:
                unplanned.append(
                    (
                        n,
                        "no chain of tiles can reach its view from the other cameras' grids (walls "
                        "or doorways too narrow for the tiles; add half tiles or check the walls)",
                    )
                )
                del cands[n]
    names = [c.name for c in site.cameras if c.name in cands]
    orders = []
    if names:
        if options.order in ("auto", "site"):
            orders.append(("site", names))
        if options.order in ("auto", "tsp") and len(names) > 2:
            anchors = []
            for n in names:
                c = cands[n][0]
                anchors.append((c.a0 + c.cols // 2, c.b0 + c.rows // 2))
            D = _walking_distances(lmap, anchors)
            paths = _tsp_paths(D)
            n_paths = options.n_orders if options.n_orders else (3 if len(names) <= 40 else 1)
            for q, path in enumerate(paths[:n_paths]):
                orders.append((f"tsp{q}" if q else "tsp", [names[k] for k in path]))
                if options.order == "auto" and len(names) <= 40:
                    orders.append((f"tsp{q}-reversed", [names[k] for k in path[::-1]]))
    best_q = {n: c[0].quality for n, c in cands.items()}
    est = {n: float(min(len(c.tiles) for c in cs)) for n, cs in cands.items()}
    best = None
    for oi, (label, order) in enumerate(orders):
        pl = _Planner(lmap, graph, views, inv, options)
        failed = []
        for k, name in enumerate(order):
            done = n_cam + (oi * len(order) + k) * n_cam // max(len(orders) * len(order), 1)
            call(progress, done, 2 * n_cam, f"planning {name} ({label} order)")
            if not _visit(pl, name, cands[name], order[k + 1 :], best_q, est, cands):
                failed.append(name)
        extra = [(n, _REASON_NO_CHAIN) for n in failed]
        plan = _to_plan(site, lattice, lmap, graph, pl, unplanned + extra, label, 0.0, t_analyse)
        key = (len(failed), plan.moves_total, plan.carry_m_total, len(plan.steps))
        if best is None or key < best[0]:
            best = (key, plan)
    call(progress, 2 * n_cam, 2 * n_cam, "plan done")
    if best is None:  # nothing plannable: an empty plan whose ``unplanned`` says why
        plan = _to_plan(
            site, lattice, lmap, graph, _Planner(lmap, graph, views, inv, options), unplanned, "none", 0.0, t_analyse
        )
    else:
        plan = best[1]
    stats = dict(plan.stats, time_s=round(time.perf_counter() - t0, 3), orders_tried=len(orders))
    return replace(plan, stats=stats)


_REASON_NO_CHAIN = (
    "no chain of tiles can reach its grid with this inventory (a passage needs more half tiles in "
    "a row than there are, or the view's surroundings need more blank tiles); add tiles or re-aim "
    "the camera"
)


def _visit(
    pl: _Planner,
    name: str,
    cands: list[GridCandidate],
    upcoming: list[str] = (),
    best_quality: dict | None = None,
    est_moves: dict | None = None,
    all_cands: dict | None = None,
) -> bool:
    """Plan the photo of one camera from the current floor state (greedy step of :func:`plan_site`)."""
    view = pl.views[name]
    opt = pl.opt
    # zero-move reuse: the floor already shows this camera a valid grid
    if pl.steps and opt.reuse and opt.merge:
        grid = pl.photo_grid(view, pl.present)
        if grid is not None and _grid_quality(view, grid) >= opt.min_quality_ratio * (best_quality or {}).get(name, 0):
            cur = pl.steps[-1]
            cur.cameras.append(name)
            cur.grids[name] = grid + (_grid_quality(view, grid),)
            return True
    # grids shared with the next cameras of the order (they then cost no move)
    options: list[tuple[GridCandidate, float]] = [(c, 0.0) for c in cands]
    if opt.lookahead and opt.merge and opt.reuse and upcoming and best_quality is not None:
        group = [view]
        for nxt in upcoming[: opt.lookahead]:
            group.append(pl.views[nxt])
            jv = joint_view(group)
            if not jv.full.any():
                break
            js = grid_candidates(
                jv, pl.lmap, pl.inv["dotted"], replace(opt, min_quality_ratio=1e-9, max_candidates=30), pl.g
            )
            ok = []
            for c in js:
                if all(
                    _grid_quality(v, (c.a0, c.b0, c.cols, c.rows)) >= opt.min_quality_ratio * best_quality[v.name]
                    for v in group
                ):
                    ok.append(c)
            if not ok:
                break
            bonus = float(sum(est_moves.get(v.name, 4.0) for v in group[1:]))
            options += [(replace(c, quality=_grid_quality(view, (c.a0, c.b0, c.cols, c.rows))), bonus) for c in ok[:6]]
    # rank by an approximate cost from one Dijkstra, simulate the best few exactly
    present = pl.present
    if present:
        cost = pl.node_costs(view, set(), present, opt.reuse)
        all_nodes = np.unique([pl.g.nid("full", a, b) for c, _ in options for a, b in c.tiles])
        d, _ = _shortest(pl.g, cost, [t.node for t in present.values()], all_nodes)
        pres_dotted = {t.node for t in present.values() if t.kind == "dotted"}
        scored = []
        for ci, (c, bonus) in enumerate(options):
            nodes = [pl.g.nid("full", a, b) for a, b in c.tiles]
            own = np.array([0.0 if (n in pres_dotted and opt.reuse) else 1.0 for n in nodes])
            bridge = float(np.min(d[nodes] - cost[nodes]))  # to the cheapest entry tile
            approx = bridge + float(own.sum())
            if np.isfinite(approx) and approx < _BIG / 2:
                scored.append((approx - bonus, -c.quality, ci))
        scored.sort()
        pick = [options[ci] for _, _, ci in scored[: opt.n_exact]]
        # always simulate the best shared grid too
        shared = [x for x in scored if options[x[2]][1] > 0]
        if shared and options[shared[0][2]] not in pick:
            pick.append(options[shared[0][2]])
        if not pick:
            return False
    else:
        by_tiles = sorted(options, key=lambda cb: (len(cb[0].tiles) - cb[1], -cb[0].quality))
        pick = by_tiles[:1]
    # one-step lookahead: tiles still to lay to bridge from this grid to the next camera's grids
    future = {}
    if opt.future_weight and all_cands and upcoming and upcoming[0] in all_cands and len(pick) > 1:
        nxt = {pl.g.nid("full", a, b) for c in all_cands[upcoming[0]] for a, b in c.tiles}
        here = {pl.g.nid("full", a, b) for c, _ in pick for a, b in c.tiles}
        base = np.where(pl.g.node_shape == 0, 1.0, opt.half_cost)
        base[~pl.g.valid] = _BIG
        dn, _ = _shortest(pl.g, base, sorted(nxt), sorted(here))
        for k, (c, bonus) in enumerate(pick):
            if bonus > 0:
                future[k] = 0.0
            else:
                v = float(min(dn[pl.g.nid("full", a, b)] for a, b in c.tiles))
                future[k] = v if np.isfinite(v) and v < _BIG / 2 else 0.0
    best = None
    for k, (c, bonus) in enumerate(pick):
        res = pl.simulate(name, c)
        if res is None:
            continue
        steps, ids = res
        moves = sum(len(s.new) for s in steps)
        key = (moves - bonus + opt.future_weight * future.get(k, 0.0), len(steps), -c.quality)
        if best is None or key < best[0]:
            best = (key, steps, ids)
    if best is None:
        return False
    _, steps, ids = best
    if not pl.try_merge(name, steps):
        pl.commit(steps, ids)
    else:
        pl.n_ids = ids.n
    return True


def _last_laid_stays(pl: _Planner) -> int:
    """Reorder each step's laying so that its last tile stays into the next step where possible.

    Olsen & Hoover (Sec. 5): "the position of the domino deployed last in the previous leap was
    maintained". Any laying order in which every tile touches a kept or earlier tile is valid, so
    a tile kept into the next step is moved to the end when the others stay connected without it.
    Returns the number of transitions where the last-laid tile stays.
    """
    n_ok = 0
    for k in range(len(pl.steps) - 1):
        st, nxt = pl.steps[k], pl.steps[k + 1]
        if not st.new:
            continue
        if st.new[-1] in nxt.tiles:
            n_ok += 1
            continue
        prev = pl.steps[k - 1].tiles if k else {}
        kept = [t.node for pid, t in st.tiles.items() if pid in prev]
        for pid in reversed(st.new):
            if pid not in nxt.tiles:
                continue
            rest = [st.tiles[q].node for q in st.new if q != pid]
            if kept:
                order = pl.connected_from(kept, rest)
            else:  # first step: the first tile is free, each next one touches an earlier one
                order = pl.connected_from(rest[:1], rest[1:]) if rest else []
                order = None if order is None else rest[:1] + order
            if order is None:
                continue
            have = set(kept) | set(order)
            if kept or rest:
                if not any(pl.g.adjoin(st.tiles[pid].node, m) for m in have):
                    continue
            pid_of = {t.node: q for q, t in st.tiles.items()}
            st.new = [pid_of[n] for n in order] + [pid]
            n_ok += 1
            break
    return n_ok


def _to_plan(
    site,
    lattice: Lattice,
    lmap: LatticeMap,
    graph: TileGraph,
    pl: _Planner,
    unplanned,
    label: str,
    elapsed: float,
    t_analyse: float,
) -> Plan:
    target = site.target
    last_kept = _last_laid_stays(pl)
    steps = pl.steps
    # placements: steps they lie in, adjoins at laying time
    info: dict[str, dict] = {}
    for k, st in enumerate(steps):
        prev = steps[k - 1].tiles if k else {}
        for pid, t in st.tiles.items():
            d = info.setdefault(pid, {"tile": t, "steps": [], "adjoins": []})
            d["steps"].append(k)
        laid_before = [t for pid, t in st.tiles.items() if pid in prev]
        for pid in st.new:
            t = st.tiles[pid]
            adj = [o.pid for o in laid_before if graph.adjoin(t.node, o.node)]
            info[pid]["adjoins"] = adj
            laid_before.append(t)
    placements = []
    centre: dict[str, np.ndarray] = {}
    for pid in sorted(info, key=lambda s: int(s[1:])):
        d = info[pid]
        t = d["tile"]
        shape, a, b = graph.node_tile(t.node)
        p = lattice.placement(
            pid,
            t.kind,
            lmap.i0 + a,
            lmap.j0 + b,
            steps=tuple(d["steps"]),
            adjoins=tuple(d["adjoins"]),
            surveyed=False,
            sigma_m=0.0012,
            sigma_yaw_deg=0.05,
        )
        placements.append(p)
        centre[pid] = p.outline_world_m(target).mean(axis=0)
    kinds = {p.id: p.kind for p in placements}
    # moves with "from": nearest removed placement of the same kind, else the stock
    plan_steps = []
    carry = 0.0
    for k, st in enumerate(steps):
        prev = steps[k - 1].tiles if k else {}
        removed = [pid for pid in prev if pid not in st.tiles]
        moves = []
        for pid in st.new:
            same = [r for r in removed if kinds[r] == kinds[pid]]
            src = None
            if same:
                dist = [float(np.linalg.norm(centre[r] - centre[pid])) for r in same]
                j = int(np.argmin(dist))
                src = same[j]
                carry += dist[j]
                removed.remove(src)
            moves.append((pid, src))
        plan_steps.append(
            PlanStep(k, tuple(sorted(st.tiles, key=lambda s: int(s[1:]))), tuple(moves), tuple(st.cameras))
        )
    cams = []
    for k, st in enumerate(steps):
        for name in st.cameras:
            a0, b0, w, h, q = st.grids[name]
            i0, j0 = lmap.i0 + a0, lmap.j0 + b0
            origin = lattice.dot_world_m(i0, j0)[0]
            ax = lattice.axes_m
            grid = GridSpec(
                rows=h, cols=w, origin_m=tuple(origin), row_step_m=tuple(ax[:, 1]), col_step_m=tuple(ax[:, 0])
            )
            cams.append(PlannedCamera(name, k, grid, float(q), tuple(site.camera(name).position_m)))
    warnings = []
    from ..coverage import nadir_angle_deg

    for c in cams:
        nad = nadir_angle_deg(site.camera(c.name).to_camera())
        if nad < 30.0:
            warnings.append(
                f"{c.name}: optical axis {nad:.0f} deg from straight down; Tsai's coplanar solution "
                "is ill-conditioned when the floor is nearly parallel to the image plane; tilt it to "
                ">= 30 deg from the vertical"
            )
    moves_total = sum(len(s.moves) for s in plan_steps)
    order_of = {c.name: k for k, c in enumerate(site.cameras)}
    unplanned = sorted(unplanned, key=lambda u: order_of.get(u[0], 0))
    stats = {
        "order": label,
        "time_s": round(elapsed, 3),
        "analyse_s": round(t_analyse, 3),
        "steps": len(plan_steps),
        "photo_steps": sum(1 for s in plan_steps if s.cameras),
        "placements": len(placements),
        "last_laid_kept": f"{last_kept}/{sum(1 for s in steps[:-1] if s.new)}",
    }
    return Plan(
        target=target,
        lattice=lattice,
        placements=tuple(placements),
        steps=tuple(plan_steps),
        cameras=tuple(cams),
        unplanned=tuple(unplanned),
        moves_total=moves_total,
        carry_m_total=round(carry, 3),
        warnings=tuple(warnings),
        stats=stats,
    )
