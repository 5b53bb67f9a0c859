"""The leapfrog planner: :func:`plan_site` (see the package docstring for the model).

Size: over 800 lines because the two ways of laying a site (a camera order through :func:`_visit`,
a block sequence through :func:`_follow_blocks`, which falls back on :func:`_visit`) and the plan
they make (:func:`_to_plan`) share one planner state and its helpers; the seams that exist are
split off already (transitions, cover, improve, ranking, solvability, extras).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from ...progress import ProgressFn, call
from ...target import GridSpec
from ..layout import KIND_SHAPE, SHAPE_NAMES, Lattice, LatticeMap, build_lattice_map, lattice_map_extent
from .blocks import Block, block_candidates
from .candidates import GridCandidate, _grid_quality, grid_candidates
from .cover import BlockCosts, choose_blocks, greedy_cover
from .extras import extra_photo_candidates, with_extra_photos
from .graph import TileGraph, _shortest
from .improve import improve_block_runs
from .lattices import on_shifted_lattices
from .options import _BIG, PlanOptions
from .ordering import _tsp_paths, _walking_distances
from .ranking import PlanErrors, _most_accurate, _split_revisits, no_worse_than
from .result import Plan, PlannedPhoto, PlanStep
from .roi import region_of_interest
from .solvability import SolvabilityGuard, guard_limit
from .transitions import _Planner, _Step, _Target
from .visibility import CameraView, analyse_view, joint_view, union_seen_view

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from ...plan.site import Site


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


def _analyse(site, lattice, roi, inv, options, progress):
    """Lattice map (on ``roi`` when given), tile graph, views and grid candidates of every camera;
    cameras outside the tile-graph component holding most of them are unplanned. Returns
    (lmap, graph, views, cands, unplanned, split) where ``split`` says some were cut off."""
    lmap = build_lattice_map(site.floor_m, site.walls_m, lattice, roi)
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
    # keep the tile-graph component holding most plannable cameras (others cannot be tied to it)
    comp_of = {n: int(graph.comp[graph.nid("full", *c[0].tiles[0])]) for n, c in cands.items()}
    split = False
    if comp_of:
        counts = np.bincount(list(comp_of.values()))
        main = int(np.argmax(counts))
        for n in list(cands):
            if comp_of[n] != main:
                split = True
                unplanned.append(
                    (
                        n,
                        "no chain of tiles can reach its view from the other cameras' grids (walls "
                        "or doorways too narrow for the tiles; add half tiles or check the walls)",
                    )
                )
                del cands[n]
    return lmap, graph, views, cands, unplanned, split


#: the local search and the accuracy tie-break run on sites of up to this many cameras (a user
#: re-planning a room or a corridor; on the 18- and 32-camera offices they doubled to quadrupled the
#: planning time for 1-4 moves: docs/benchmarks/leapfrog.md)
_SMALL_SITE = 16


def plan_site(site: Site, options: PlanOptions = PlanOptions(), progress: ProgressFn | None = None) -> Plan:
    """Plan the leapfrog deployment of a :class:`core.plan.site.Site` (see the module docstring).

    Where the site file fixes no lattice, a small site's plan that leaves a camera unplanned or
    moves more than ``options.lattice_shift_above`` x 4 tiles per camera is also planned on
    lattices shifted by a fraction of a pitch, and the better plan kept (:mod:`.lattices`; its
    ``lattice`` says which).

    Args:
        site: the site (cameras, floor, walls, inventory, target, lattice).
        options: planning options.
        progress: optional progress callback.

    Returns:
        A :class:`Plan`; cameras that cannot be planned are listed in ``unplanned`` with a reason
        (when none can be planned, the plan has no steps).
    """
    t0 = time.perf_counter()
    plan = _plan_on_lattice(site, options, progress)
    if (
        options.lattice_shifts
        and site.lattice_origin_m is None
        and options.strategy in ("auto", "blocks")
        and len(site.cameras) <= _SMALL_SITE
        and (plan.unplanned or plan.moves_total > options.lattice_shift_above * 4 * len(site.cameras))
    ):
        call(progress, 0, 1, "planning on shifted lattices")
        plan = on_shifted_lattices(site, plan, options, _plan_on_lattice)
        plan = replace(plan, stats=dict(plan.stats, time_s=round(time.perf_counter() - t0, 3)))
    return plan


def _plan_on_lattice(site: Site, options: PlanOptions, progress: ProgressFn | None = None) -> Plan:
    """:func:`plan_site` on the site's own lattice."""
    t0 = time.perf_counter()
    lattice = site.lattice
    inv = site.inventory.as_dict()
    n_cam = len(site.cameras)
    _, _, ni, nj = lattice_map_extent(site.floor_m, lattice)
    roi = region_of_interest(site, lattice) if ni * nj > options.roi_min_cells else None
    lmap, graph, views, cands, unplanned, split = _analyse(site, lattice, roi, inv, options, progress)
    if roi is not None and split:  # walls cut a corridor: the whole box between the windows, once
        roi = region_of_interest(site, lattice, hulls=True)
        lmap, graph, views, cands, unplanned, split = _analyse(site, lattice, roi, inv, options, progress)
    t_analyse = time.perf_counter() - t0
    names = [c.name for c in site.cameras if c.name in cands]
    orders = []
    if names:
        # (with blocks in the plan too, a big site's file order is not worth a run)
        big_auto = options.strategy == "auto" and options.order == "auto" and len(names) > 40
        if options.order in ("auto", "site") and not big_auto:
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
    runs: list[tuple[str, list[str] | Callable[..., list[str]]]] = []  # a camera order or a block sequence
    if options.strategy in ("auto", "cameras"):
        runs += [(label, order) for label, order in orders]
    if options.strategy in ("auto", "blocks", "greedy") and names:
        runs += _block_runs(lmap, graph, views, inv, options, names, best_q, orders)
    best = None
    tied: list = []  # (key, run index, plan, planner) of every run
    shared_cache: dict = {}
    guard = SolvabilityGuard(site, limit=guard_limit(options.weak_fraction))
    nadir_deg = _nadir_angles_deg(site)
    errors = PlanErrors(site) if options.predict else None

    def run_one(label, plan_of, moves_cap=None):
        """(key, plan, planner) of one run; None when a block run's moves exceed ``moves_cap``."""
        pl = _Planner(lmap, graph, views, inv, options)
        pl.cache = shared_cache
        if isinstance(plan_of, list):  # a camera order
            failed = []
            for k, name in enumerate(plan_of):
                if not _visit(pl, name, cands[name], plan_of[k + 1 :], best_q, est, cands):
                    failed.append(name)
        else:  # a block sequence
            failed = plan_of(pl, cands, best_q, est, moves_cap)
            if failed is None:
                return None
        to_revisit = [n for n in options.revisit if n in cands and n not in failed]
        if options.close_loop and len(pl.steps) > 1:
            to_revisit += [n for n in _loop_closer(pl, cands) if n not in to_revisit]
        missed = len(to_revisit) - _revisit(pl, to_revisit, cands, best_q, est)
        extra = [(n, pl.no_chain_reason(pl.views[n], cands[n])) for n in failed]
        plan = _to_plan(site, lattice, lmap, graph, pl, unplanned + extra, label, 0.0, t_analyse, nadir_deg)
        # photos whose own Tsai would refuse their grid rank right after the cameras not planned
        key = (len(failed), missed, guard.refused(plan), plan.moves_total, plan.carry_m_total, len(plan.steps))
        return key, plan, pl

    block_keys = []
    for oi, (label, plan_of) in enumerate(runs):
        done = n_cam + oi * n_cam // max(len(runs), 1)
        call(progress, done, 2 * n_cam, f"planning ({label})")
        key, plan, pl = run_one(label, plan_of)
        tied.append((key, oi, plan, pl))
        if getattr(plan_of, "sequence", None) is not None:
            block_keys.append((key, oi, plan_of))
        if best is None or key < best[0]:
            best = (key, plan, pl)
    # the local search and the tie-break keep only plans no worse than the beam search's beyond moves
    keep = no_worse_than(best[1], errors, guard) if best is not None else None
    # local improvement of the best block sequences (drop, swap, replace a block)
    if (
        options.improve
        and best is not None
        and block_keys
        and len(names) <= _SMALL_SITE
        and options.strategy in ("auto", "blocks")
    ):
        call(progress, 2 * n_cam - 1, 2 * n_cam, "improving the best block sequences")
        best = improve_block_runs(
            run_one, block_keys, best, tied, options.improve, options.improve_alternatives, keep=keep
        )
    info: dict = {}
    if (
        best is not None
        and keep is not None
        and errors is not None
        and options.tie_break > 1
        and len(names) <= _SMALL_SITE
    ):
        best, info = _most_accurate(best, tied, options.tie_break, errors, keep)
    call(progress, 2 * n_cam, 2 * n_cam, "plan done")
    if best is None:  # nothing plannable: an empty plan whose ``unplanned`` says why
        plan = _to_plan(
            site, lattice, lmap, graph, _Planner(lmap, graph, views, inv, options), unplanned, "none", 0.0, t_analyse
        )
    else:
        plan = best[1]
    plan, revisits = _split_revisits(plan)
    if best is not None and (options.predict or revisits):  # (a revisit's moves are there for its photo)
        extras = extra_photo_candidates(best[2], plan, views, lattice, lmap, site) if options.extra_photos else []
        names = {c.name for c in extras}
        extras += [c for c in revisits if c.name not in names]
        # (the ranking's prediction of this plan, when it made one: the same network, the same photos)
        known = errors.known(plan) if errors is not None and not revisits else None
        plan, extra_info = with_extra_photos(
            site, plan, extras, decide=not (options.all_extra_photos or revisits), predicted_without_mm=known
        )
        info.update(extra_info)
        kept = {c.name for c in plan.extra_photos}
        loop = sorted({c.camera_name for c in revisits if c.name in kept})
        if loop:  # the fixed cameras whose revisit photo closes a loop (survey_skeleton fits their principal point)
            info["loop_cameras"] = loop
    weak = guard.weak_photos(plan)
    if weak:
        plan = replace(plan, warnings=plan.warnings + tuple(guard.warning(n, r) for n, r in weak))
    stats = dict(
        plan.stats,
        time_s=round(time.perf_counter() - t0, 3),
        orders_tried=len(runs),
        map_cells=int(ni * nj),
        roi_cells=int(ni * nj if roi is None else roi.sum()),
        graph_nodes=int(graph.N),
        **info,
    )
    return replace(plan, stats=stats)


def _revisit(pl: _Planner, names: list, cands: dict, best_q: dict, est: dict) -> int:
    """Lay the chain on, after every other camera, into the view of each camera of ``names`` once
    more and photograph it there (``PlanOptions.revisit``: a fixed camera seeing the chain's end
    closes the loop of a chain that ends near where it began). A camera photographed in the last
    step already is not revisited. Returns how many were revisited."""
    done = 0
    for name in names:
        if pl.steps and name in pl.steps[-1].cameras:
            continue
        done += bool(_visit(pl, name, cands[name], [], best_q, est, cands))
    return done


def _loop_closer(pl: _Planner, cands: dict) -> list:
    """The camera of the first step whose best grid lies nearest the chain's end (``PlanOptions.close_loop``)."""
    first = [n for n in pl.steps[0].cameras if n in cands]
    cells = pl.dotted_cells(pl.present)
    if not first or not cells:
        return []
    end = np.mean(np.array(cells, float), axis=0)

    def dist(n: str) -> float:
        c = cands[n][0]
        return float(np.hypot(c.a0 + c.cols / 2 - end[0], c.b0 + c.rows / 2 - end[1]))

    return [min(first, key=dist)]


@dataclass(frozen=True, eq=False)
class _BlockRun:
    """A planner run laying one block sequence: ``run(planner, cands, best_q, est)``.

    The local search (:func:`.improve.improve_block_runs`) reads ``sequence``, ``label``, ``blocks``
    and ``costs`` and makes a neighbouring run with :meth:`with_sequence`. Runs over the same blocks
    share ``prefixes`` (None: not kept): the floor states after each block sequence's prefix laid,
    so a neighbouring sequence is planned on from the longest prefix it shares (:func:`_follow_blocks`).
    """

    label: str
    blocks: list
    sequence: tuple
    costs: BlockCosts
    thr_shared: dict
    follow: Callable
    prefixes: dict | None = None

    def __call__(self, pl, cands, best_q, est, moves_cap=None):
        return self.follow(
            pl, self.blocks, self.sequence, cands, best_q, est, self.thr_shared, self.prefixes, moves_cap
        )

    def with_sequence(self, seq) -> _BlockRun:
        """The same run laying the block sequence ``seq`` instead."""
        return replace(self, sequence=tuple(seq))


def _block_runs(lmap, graph, views, inv, options, names, best_q, orders) -> list:
    """(label, run) pairs for the block strategies: each run lays one block sequence with a planner."""
    thr_single = {n: options.min_quality_ratio * q for n, q in best_q.items()}
    tsp = next((o for label, o in orders if label.startswith("tsp")), names)
    out = []

    costs_cache: dict = {}
    # (small sites, where the local search plans many neighbouring sequences: the floor states after
    # every prefix; a big site plans one or two sequences and would only pay for the copies)
    keep_prefixes = len(names) <= _SMALL_SITE and options.improve > 0

    def costs_of(blocks):
        if id(blocks) not in costs_cache:
            costs_cache[id(blocks)] = (blocks, BlockCosts(blocks), {} if keep_prefixes else None)
        return costs_cache[id(blocks)][1:]

    def follow(pl, blocks, seq, cands, best_q_, est, thr_shared, prefixes, moves_cap):
        return _follow_blocks(pl, blocks, seq, tsp, cands, best_q_, est, thr_single, thr_shared, prefixes, moves_cap)

    def make(label, blocks, seq, thr_shared):
        costs, prefixes = costs_of(blocks)
        return _BlockRun(label, blocks, tuple(seq), costs, thr_shared, follow, prefixes)

    def add(label, blocks, seq, thr_shared):
        out.append((label, make(label, blocks, seq, thr_shared)))

    if options.strategy == "greedy":
        blocks = block_candidates(views, lmap, graph, inv["dotted"], {n: 0.0 for n in names}, options)
        add("greedy", blocks, greedy_cover(blocks, names), {n: 0.0 for n in names})
        return out
    share = min(options.share_quality_ratio, options.min_quality_ratio)
    small = len(names) <= 40
    # small sites: also the blocks whose shared grids span twice the floor (a search over the smaller
    # set sometimes finds a plan that the bigger one misses; the fewest moves win)
    levels = [share] + ([2 * share] if small and 2 * share < options.min_quality_ratio else [])
    every = block_candidates(views, lmap, graph, inv["dotted"], {n: share * q for n, q in best_q.items()}, options)
    for level in levels[::-1]:
        thr_shared = {n: level * q for n, q in best_q.items()}
        blocks = _shared_or_single(every, thr_single, thr_shared)
        # small sites: the narrow beam's sequences and the wide one's (neither finds all the best plans)
        widths = sorted({options.beam_width_small, options.beam_width}) if small else [options.beam_width_large]
        found = []
        # small sites: one BlockCosts for both widths, its estimates cached (big ones search once,
        # near the last block only: full rows of estimates would cost more than they save)
        costs = BlockCosts(blocks) if small else BlockCosts(blocks, cache_blocks=0)
        for width in widths:
            for seq in choose_blocks(
                blocks,
                names,
                beam_width=width,
                lams=(1.0, 2.0, 3.0) if small else (2.0,),
                n_best=4 if small else 1,
                costs=costs,
            ):
                if seq not in found:
                    found.append(seq)
        tag = "" if level == share else f"@{level:g}"
        for q, seq in enumerate(found):
            add(f"blocks{q if q else ''}{tag}", blocks, seq, thr_shared)
        if small:  # the greedy set cover over the same blocks is one more candidate
            add(f"blocks-greedy{tag}", blocks, greedy_cover(blocks, names), thr_shared)
    return out


def _shared_or_single(blocks: list[Block], thr_single: dict, thr_shared: dict) -> list[Block]:
    """Blocks with the grids they may be used for: a grid below ``thr_single`` only where at least two
    cameras share the block (each above ``thr_shared``)."""
    out = []
    for b in blocks:
        shared_ok = {c: g for c, g in b.grids.items() if g[4] >= thr_shared.get(c, np.inf)}
        if len(shared_ok) >= 2:
            grids = shared_ok
        else:
            grids = {c: g for c, g in b.grids.items() if g[4] >= thr_single.get(c, np.inf)}
        if grids:
            out.append(replace(b, grids=grids))
    return out


def _photographed(pl: _Planner) -> set:
    return {c for st in pl.steps for c in st.cameras}


def _lay_block(pl: _Planner, block: Block, grids: dict) -> bool:
    """Lay ``block`` from the present floor so that every camera of ``grids`` is shown its grid."""
    g = pl.g
    names = list(grids)
    view = union_seen_view([pl.views[c] for c in names])
    target = _Target(tuple(g.nid("full", a, b) for a, b in block.tiles), block.cells, view, dict(grids))
    res = pl.simulate_target(target)
    if res is None:
        return False
    steps, ids = res
    if not pl.try_merge(steps):
        pl.commit(steps, ids)
    else:
        pl.n_ids = ids.n
    return True


def _photograph_free(pl: _Planner, names, thr_single: dict, thr_shared: dict) -> None:
    """Add to the present step every camera not yet photographed that it already shows a valid grid."""
    if not pl.steps:
        return
    cur = pl.steps[-1]
    done = _photographed(pl)
    dotted = [t.node for t in cur.tiles.values() if t.kind == "dotted"]
    if not dotted:
        return
    g = pl.g
    a_lo, a_hi = int(g.node_a[dotted].min()), int(g.node_a[dotted].max()) + 2
    b_lo, b_hi = int(g.node_b[dotted].min()), int(g.node_b[dotted].max()) + 2
    for c in names:
        if c in done:
            continue
        wa0, wb0, wa1, wb1 = pl.views[c].window
        if wa0 >= a_hi or wa1 <= a_lo or wb0 >= b_hi or wb1 <= b_lo:
            continue  # the camera sees none of the tiles
        grid = pl.photo_grid(pl.views[c], cur.tiles)
        if grid is None:
            continue
        q = _grid_quality(pl.views[c], grid)
        if q >= (thr_shared[c] if cur.cameras else thr_single[c]):
            cur.cameras.append(c)
            cur.grids[c] = grid + (q,)


def _floor_states(steps: list[_Step]) -> list[_Step]:
    """A copy of a planner's steps that later laying cannot change (the tiles are never changed;
    containers shared by two steps stay shared)."""
    memo: dict[int, object] = {}

    def cp(x):
        if id(x) not in memo:
            memo[id(x)] = type(x)(x)
        return memo[id(x)]

    return [_Step(cp(st.tiles), cp(st.new), cp(st.cameras), cp(st.grids)) for st in steps]


def _moves_so_far(steps: list[_Step]) -> int:
    """The tile moves of a planner's steps as :func:`_to_plan` counts them (new tiles, less those
    :func:`_no_relay` finds staying): laying on only adds moves, so no plan continuing these steps
    moves fewer tiles."""
    moves = 0
    for k, st in enumerate(steps):
        moves += len(st.new)
        if k:
            prev = steps[k - 1].tiles
            lifted = {(t.node, t.kind) for pid, t in prev.items() if pid not in st.tiles}
            if lifted:
                moves -= sum((st.tiles[pid].node, st.tiles[pid].kind) in lifted for pid in st.new)
    return moves


def _follow_blocks(
    pl,
    blocks,
    seq,
    order,
    cands,
    best_q,
    est,
    thr_single,
    thr_shared,
    prefixes: dict | None = None,
    moves_cap: int | None = None,
) -> list[str] | None:
    """Lay the blocks of ``seq`` in turn (cameras they serve that are not photographed yet), then the
    cameras left one at a time along ``order``; returns the cameras that could not be planned, or
    None as soon as the plan moves more than ``moves_cap`` tiles (the local search's neighbours that
    cannot win: :func:`.improve.improve_block_runs`).

    With ``prefixes`` (shared by the runs over the same ``blocks``), the planner starts from the
    state after the longest prefix of ``seq`` laid before (its steps, tile ids and failures: laying
    is deterministic, so the plan is the one laying every block would give) and records the states
    after each further prefix.
    """
    failed: list[str] = []
    start = 0
    if prefixes is not None and pl.steps == [] and pl.n_ids == 0:
        for i in range(len(seq), 0, -1):
            hit = prefixes.get(tuple(seq[:i]))
            if hit is not None:
                steps, pl.n_ids, done_failed = hit
                pl.steps, failed, start = _floor_states(steps), list(done_failed), i
                break
    else:
        prefixes = None
    for i in range(start, len(seq)):
        if prefixes is not None and i > start:
            prefixes.setdefault(tuple(seq[:i]), (_floor_states(pl.steps), pl.n_ids, tuple(failed)))
        b = blocks[seq[i]]
        done = _photographed(pl)
        todo = {c: gr for c, gr in b.grids.items() if c not in done and c in cands}
        if not todo:
            continue
        if not _lay_block(pl, b, todo):
            for c in sorted(todo, key=lambda c: -todo[c][4]):
                if c in _photographed(pl) or c in failed:
                    continue
                if todo[c][4] >= thr_single[c] and _lay_block(pl, b, {c: todo[c]}):
                    continue
                if not _visit(pl, c, cands[c], [], best_q, est, cands):
                    failed.append(c)
        _photograph_free(pl, order, thr_single, thr_shared)
        if moves_cap is not None and _moves_so_far(pl.steps) > moves_cap:
            return None
    if prefixes is not None and len(seq) > start:
        prefixes.setdefault(tuple(seq), (_floor_states(pl.steps), pl.n_ids, tuple(failed)))
    if moves_cap is not None and _moves_so_far(pl.steps) > moves_cap:
        return None
    left = [c for c in order if c in cands and c not in _photographed(pl) and c not in failed]
    for k, c in enumerate(left):
        if c in _photographed(pl):
            continue
        if not _visit(pl, c, cands[c], left[k + 1 :], best_q, est, cands):
            failed.append(c)
        _photograph_free(pl, order, thr_single, thr_shared)
        if moves_cap is not None and _moves_so_far(pl.steps) > moves_cap:
            return None
    return failed


def _visit(
    pl: _Planner,
    name: str,
    cands: list[GridCandidate],
    upcoming: Sequence[str] = (),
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
            ok = _shared_grids(pl, group, best_quality)
            if not ok:
                break
            bonus = float(sum(est_moves.get(v.name, 4.0) for v in group[1:]))  # type: ignore[union-attr]  # given with best_quality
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
    if not pl.try_merge(steps):
        pl.commit(steps, ids)
    else:
        pl.n_ids = ids.n
    return True


def _shared_grids(pl: _Planner, group: list[CameraView], best_quality: dict) -> list[GridCandidate]:
    """Grids every camera of ``group`` sees well enough (``min_quality_ratio`` of its best), from
    their joint view; cached on ``pl.cache`` (the orders and block runs of one site meet the same
    groups again)."""
    key = ("shared", tuple(v.name for v in group))
    hit = pl.cache.get(key)
    if hit is not None:
        return hit
    opt = pl.opt
    jv = joint_view(group)
    ok: list[GridCandidate] = []
    if jv.full_w.any():
        js = grid_candidates(
            jv, pl.lmap, pl.inv["dotted"], replace(opt, min_quality_ratio=1e-9, max_candidates=30), pl.g
        )
        for c in js:
            if all(
                _grid_quality(v, (c.a0, c.b0, c.cols, c.rows)) >= opt.min_quality_ratio * best_quality[v.name]
                for v in group
            ):
                ok.append(c)
    pl.cache[key] = ok
    return ok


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


def grid_spec(lattice: Lattice, lmap: LatticeMap, grid: Sequence[int]) -> GridSpec:
    """The world :class:`GridSpec` of a grid (a0, b0, cols, rows) in local map indices."""
    a0, b0, w, h = grid[:4]
    origin = lattice.dot_world_m(lmap.i0 + a0, lmap.j0 + b0)[0]
    ax = lattice.axes_m
    return GridSpec(rows=h, cols=w, origin_m=tuple(origin), row_step_m=tuple(ax[:, 1]), col_step_m=tuple(ax[:, 0]))


def _no_relay(pl: _Planner) -> int:
    """Never lift a tile and lay another of the same kind at the same pose in the same step: such a
    new tile is the lifted one staying (it keeps its id from there on). Returns the moves saved."""
    saved = 0
    for k in range(1, len(pl.steps)):
        prev, st = pl.steps[k - 1].tiles, pl.steps[k]
        lifted = {(t.node, t.kind): pid for pid, t in prev.items() if pid not in st.tiles}
        for pid in list(st.new):
            t = st.tiles[pid]
            old = lifted.pop((t.node, t.kind), None)
            if old is None:
                continue
            saved += 1
            st.new.remove(pid)
            for later in pl.steps[k:]:
                if pid in later.tiles:
                    later.tiles = {
                        (old if q == pid else q): (prev[old] if q == pid else v) for q, v in later.tiles.items()
                    }
                    later.new = [old if q == pid else q for q in later.new]
    return saved


def _nadir_angles_deg(site) -> dict[str, float]:
    """Each site camera's optical axis angle from straight down, degrees (the plan's tilt warnings)."""
    from ..coverage import nadir_angle_deg

    return {sc.name: float(nadir_angle_deg(sc.to_camera())) for sc in site.cameras}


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
    nadir_deg: dict[str, float] | None = None,
) -> Plan:
    target = site.target
    _no_relay(pl)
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
            grid = grid_spec(lattice, lmap, (a0, b0, w, h))
            cams.append(PlannedPhoto(name, k, grid, float(q), tuple(site.camera(name).position_m)))
    warnings = []
    if nadir_deg is None:
        nadir_deg = _nadir_angles_deg(site)
    for c in cams:
        nad = nadir_deg[c.name]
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
