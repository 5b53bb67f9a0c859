"""The planner's search (issue 15): cached block-cost estimates change nothing, the local search around
the best block sequences finds plans moving fewer tiles, and among plans moving as few tiles the
planner keeps the one with the lowest predicted world error."""

from __future__ import annotations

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
