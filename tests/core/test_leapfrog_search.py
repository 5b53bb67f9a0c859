"""The planner's search (issue 15): cached block-cost estimates change nothing, the local search around
the best block sequences finds plans moving fewer tiles, and among plans moving as few tiles the
planner keeps the one with the lowest predicted world error."""

from __future__ import annotations

from dataclasses import replace

import pytest

from domino_grid.core.plan.leapfrog import PlanOptions, plan_site, validate_plan
from domino_grid.core.plan.leapfrog.blocks import block_candidates
from domino_grid.core.plan.leapfrog.cover import BlockCosts, choose_blocks
from domino_grid.core.plan.leapfrog.extras import predicted_errors_mm
from domino_grid.core.plan.leapfrog.improve import neighbours, replacements
from domino_grid.core.plan.leapfrog.planner import _analyse
from domino_grid.core.plan.leapfrog.solvability import SolvabilityGuard
from domino_grid.core.sim.planning_sites import room_site


@pytest.fixture(scope="module")
def room():
    return room_site(0)


def test_cached_block_costs_give_the_same_sequences_as_fresh_estimates(room):
    opt = PlanOptions()
    inv = room.inventory.as_dict()
    lmap, graph, views, cands, _, _ = _analyse(room, room.lattice, None, inv, opt, None)
    names = sorted(cands)
    blocks = block_candidates(views, lmap, graph, inv["dotted"], {n: 0.1 * c[0].quality for n, c in cands.items()}, opt)
    assert len(blocks) > 50
    shared = BlockCosts(blocks)  # one cache for both widths, as the planner uses it
    for width in (8, 32):
        fresh = choose_blocks(blocks, names, beam_width=width, costs=BlockCosts(blocks, cache_blocks=0))
        cached = choose_blocks(blocks, names, beam_width=width, costs=shared)
        assert fresh and cached == fresh
    assert shared._cache  # the estimates were kept
    # a cached estimate is the fresh one, also for a subset of targets and from a bridge
    idx = [0, 5, len(blocks) - 1]
    seg = ((float(blocks[0].a), float(blocks[0].b)), (float(blocks[0].a) + 6.0, float(blocks[0].b)))
    for s in (None, seg):
        c1, src1 = shared.from_state(3, s, idx)
        c2, src2 = BlockCosts(blocks, cache_blocks=0).from_state(3, s, idx)
        assert (c1 == c2).all() and (src1 == src2).all()


def test_among_plans_moving_as_few_tiles_the_most_accurate_is_kept(room):
    """The room's runs give several different plans of 9 moves; the least carrying one predicts
    2.2 mm over its photos' dots, another 2.06 mm: without the solvability guard the tie-break keeps
    the lower; that plan gives cam03 a grid whose own Tsai solve is weak (predicted std of f 2.7 %
    of f, above the guard's 2.5 % and the beam search plan's worst photo, 2.3 %), so with the guard
    (the default) it is passed over and the plan kept is no less accurate than the least carrying
    and has no weak photo."""
    unguarded = PlanOptions(tie_break=6, improve=0, weak_fraction=float("inf"))
    plain = plan_site(room, PlanOptions(tie_break=0, improve=0, weak_fraction=float("inf")))
    plan = plan_site(room, unguarded)
    for p in (plain, plan):
        assert validate_plan(room, p) == [] and p.unplanned == ()
    assert plan.moves_total == plain.moves_total
    err_plain = predicted_errors_mm(room, plain, list(plain.cameras))[1]
    err = predicted_errors_mm(room, plan, list(plan.cameras))[1]
    tb = plan.stats["tie_break"]
    assert tb["plans"] >= 2 and tb["moves"] == plan.moves_total
    assert tb["least_carrying_mm"] == pytest.approx(err_plain, abs=0.01)
    assert tb["chosen_mm"] == pytest.approx(err, abs=0.01)
    assert err < err_plain - 0.05
    assert "tie_break" not in plain.stats
    guard = SolvabilityGuard(room)
    assert [n for n, _ in guard.weak_photos(plan)] == ["cam03"]
    guarded = plan_site(room, PlanOptions(tie_break=6, improve=0))
    assert validate_plan(room, guarded) == [] and guarded.unplanned == ()
    assert guarded.moves_total == plain.moves_total and guard.weak_photos(guarded) == ()
    assert predicted_errors_mm(room, guarded, list(guarded.cameras))[1] <= err_plain + 1e-9


def test_neighbours_drop_swap_and_replace_a_block(room):
    opt = PlanOptions()
    inv = room.inventory.as_dict()
    lmap, graph, views, cands, _, _ = _analyse(room, room.lattice, None, inv, opt, None)
    names = sorted(cands)
    blocks = block_candidates(views, lmap, graph, inv["dotted"], {n: 0.1 * c[0].quality for n, c in cands.items()}, opt)
    costs = BlockCosts(blocks)
    seq = choose_blocks(blocks, names, beam_width=8, costs=costs)[0]
    assert len(seq) >= 2
    nb = neighbours(blocks, seq, costs, 2)
    drops = [s for s in nb if len(s) == len(seq) - 1]
    assert sorted(map(tuple, drops)) == sorted(tuple(seq[:i] + seq[i + 1 :]) for i in range(len(seq)))
    assert [seq[1], seq[0]] + seq[2:] in nb
    served = set().union(*(set(blocks[k].grids) for k in seq))
    for s in replacements(blocks, seq, costs, 2):
        assert len(s) == len(seq) and sum(a != b for a, b in zip(s, seq)) == 1
        assert set().union(*(set(blocks[k].grids) for k in s)) >= served  # still serves every camera


def test_local_search_finds_a_plan_moving_fewer_tiles_on_the_doorway_junction():
    """The doorway T junction (12 cameras): the best block sequence of the beam search plans 30
    moves; a neighbour of it (one block replaced) plans 29, valid, every camera photographed."""
    from domino_grid.core.sim.planning_sites import t_junction_site

    site = t_junction_site(0)
    plain = plan_site(site, PlanOptions(improve=0, predict=False))
    plan = plan_site(site, PlanOptions(improve=3, predict=False))
    for p in (plain, plan):
        assert validate_plan(site, p) == [] and p.unplanned == ()
    assert plan.moves_total < plain.moves_total
    assert plan.stats["order"].endswith("+local")
    greedy = plan_site(site, PlanOptions(strategy="greedy", predict=False))
    assert "+local" not in greedy.stats["order"]  # the baseline is not improved


def _steps_of(pl):
    """A planner's steps as plain values (tiles by id with node and kind, laying order, photos)."""
    return [
        (
            sorted((pid, t.node, t.kind) for pid, t in st.tiles.items()),
            list(st.new),
            list(st.cameras),
            dict(st.grids),
        )
        for st in pl.steps
    ]


def test_block_runs_planned_on_from_a_shared_prefix_and_stopped_past_a_cap_plan_as_laid_afresh():
    """The local search plans many sequences sharing a prefix: a run started from the floor state
    recorded after that prefix (``prefixes``) gives exactly the steps of laying every block afresh,
    and a run capped at fewer moves than its plan stops (None) while one capped at its moves does not."""
    from domino_grid.core.plan.leapfrog.planner import _block_runs, _moves_so_far, _no_relay
    from domino_grid.core.plan.leapfrog.transitions import _Planner
    from domino_grid.core.sim.sample_site import sample_site

    room = sample_site(with_floorplan=False)  # 12 cameras, block sequences of 10 or more
    opt = PlanOptions()
    inv = room.inventory.as_dict()
    lmap, graph, views, cands, _, _ = _analyse(room, room.lattice, None, inv, opt, None)
    names = [c.name for c in room.cameras if c.name in cands]
    best_q = {n: c[0].quality for n, c in cands.items()}
    est = {n: float(min(len(c.tiles) for c in cs)) for n, cs in cands.items()}
    runs = [r for _, r in _block_runs(lmap, graph, views, inv, opt, names, best_q, [("site", names)])]
    run = max(runs, key=lambda r: len(r.sequence))
    assert run.prefixes is not None and len(run.sequence) >= 3
    seq = list(run.sequence)
    other = run.with_sequence(seq[:2] + seq[3:] + seq[2:3])  # shares the first two blocks

    def plan(r, cap=None, memo=True):
        pl = _Planner(lmap, graph, views, inv, opt)
        r = r if memo else replace(r, prefixes=None)
        return r(pl, cands, best_q, est, cap), pl

    fresh = {id(r): plan(r, memo=False) for r in (run, other)}
    run.prefixes.clear()
    plan(run)  # records the states after each prefix of ``run``
    assert tuple(seq[:2]) in run.prefixes
    for r in (other, run):  # ``other`` starts from ``seq[:2]``, ``run`` from its whole sequence
        failed, pl = plan(r)
        assert failed == fresh[id(r)][0] and _steps_of(pl) == _steps_of(fresh[id(r)][1])
    # the moves as the plan counts them (relays dropped), and the cap
    failed, pl = plan(run)
    moves = _moves_so_far(pl.steps)
    _no_relay(pl)
    assert moves == sum(len(st.new) for st in pl.steps)
    assert plan(run, cap=moves - 1)[0] is None
    assert plan(run, cap=moves)[0] == failed


def test_dijkstra_windows_are_the_graphs_adjacency_restricted_to_them(room):
    """The cached window adjacency is ``csr[ids][:, ids]`` entry for entry (Dijkstra's ties break
    the same way), and windowed shortest paths agree with the whole graph's where they stay inside."""
    import numpy as np

    from domino_grid.core.plan.layout import build_lattice_map
    from domino_grid.core.plan.leapfrog.graph import TileGraph

    g = TileGraph(build_lattice_map(room.floor_m, room.walls_m, room.lattice))
    rng = np.random.default_rng(3)
    for _ in range(30):
        lo = (int(rng.integers(-2, g.ni)), int(rng.integers(-2, g.nj)))
        hi = (lo[0] + int(rng.integers(3, 40)), lo[1] + int(rng.integers(3, 40)))
        ids, indices, indptr = g._window(lo, hi)
        assert (ids == g.window_ids(lo, hi)).all()
        if len(ids) >= g.N:
            continue
        sub = g.csr[ids][:, ids]
        assert (indices == sub.indices).all() and (indptr == sub.indptr).all()
        assert g._window(lo, hi)[1] is indices  # cached
    n = int(g.N // 2)
    nb = set(g.neighbours(n).tolist())
    assert nb and all(g.adjoin(n, m) == (m in nb) for m in range(g.N))
    cost = np.ones(g.N)
    src = [n]
    d_all, _ = g.dijkstra(cost, src)
    a, b = int(g.node_a[n]), int(g.node_b[n])
    d_win, _ = g.dijkstra_window(cost, src, (a - 30, b - 30), (a + 30, b + 30))
    near = np.flatnonzero(d_all <= 3)
    assert np.allclose(d_win[near], d_all[near])


def test_extra_photos_decided_from_the_rankings_prediction_as_from_their_own(room):
    """``with_extra_photos`` given the ranking's prediction of the plan (``predicted_without_mm``)
    states and decides exactly what it does predicting the plan itself, with and without extra
    photo candidates (the plan's photos taken once more in their own step stand in for them)."""
    from dataclasses import replace as dc_replace

    from domino_grid.core.plan.leapfrog.extras import with_extra_photos
    from domino_grid.core.plan.leapfrog.ranking import PlanErrors
    from domino_grid.core.plan.leapfrog.result import extra_photo_name

    plan = plan_site(room, PlanOptions(predict=False, extra_photos=False))
    assert plan.cameras and not plan.extra_photos
    errors = PlanErrors(room)
    assert errors.known(plan) is None
    err = errors(plan)
    assert errors.known(plan) == err
    extras = [dc_replace(c, name=extra_photo_name(c.name, c.step), camera=c.name) for c in plan.cameras[:2]]
    for cands in ([], extras):
        own = with_extra_photos(room, plan, cands)
        given = with_extra_photos(room, plan, cands, predicted_without_mm=err)
        assert own[1] == given[1]
        assert own[0].joint_dot_std_rms_mm == given[0].joint_dot_std_rms_mm
        assert [c.name for c in own[0].extra_photos] == [c.name for c in given[0].extra_photos]
        assert own[0].steps == given[0].steps
        assert own[1]["predicted_without_mm"] == pytest.approx(err, rel=1e-12)
