"""Floor states and the transitions between them: routes, leaps, blanks, lifts, merges."""

from __future__ import annotations

from collections.abc import Collection, Sequence
from collections.abc import Set as AbstractSet
from dataclasses import dataclass

import numpy as np

from ...target import TILE_KINDS
from ..layout import LatticeMap
from .candidates import GridCandidate
from .graph import TileGraph, _shortest
from .options import _BIG, _EPS_COST, PlanOptions
from .visibility import CameraView

#: A bridge whose rest is longer than this many inventories is followed without a new route search.
_LONG_BRIDGE_LEAPS = 2


# ----------------------------------------------------------------------------- planner internals
@dataclass
class _Tile:
    pid: str
    kind: str
    node: int


@dataclass
class _Step:
    tiles: dict  # pid -> _Tile, the floor state
    new: list  # pids laid for this step, in laying order
    cameras: list  # names
    grids: dict  # name -> (a0, b0, cols, rows, quality)


@dataclass(frozen=True, eq=False)
class _Target:
    """What a photo step must show: dotted tiles ``cluster`` and, to each camera of ``grids``, its grid.

    Attributes:
        cluster: full-tile nodes that carry the grids' dots (laid dotted), in laying preference order.
        cells: cells where dotted tiles are allowed (the grids' dots and the cluster's unseen overhang).
        view: decides strays and blanks: a dotted tile outside the cluster with a ``view.seen`` cell
            outside ``cells`` is a stray (for several cameras, the union of what they see).
        grids: camera -> (a0, b0, cols, rows, quality) it must be shown.
    """

    cluster: tuple[int, ...]
    cells: frozenset
    view: CameraView
    grids: dict


class _Planner:
    def __init__(self, lmap: LatticeMap, graph: TileGraph, views: dict, inventory: dict, options: PlanOptions):
        self.lmap, self.g, self.views, self.inv, self.opt = lmap, graph, views, dict(inventory), options
        self.steps: list[_Step] = []
        self.n_ids = 0
        self.adjoins: dict[str, list[str]] = {}
        #: results that depend on the views only, shared by the planners of one plan_site call
        self.cache: dict = {}

    # ---- state helpers
    @property
    def present(self) -> dict:
        return self.steps[-1].tiles if self.steps else {}

    def new_id(self) -> str:
        pid = f"t{self.n_ids:02d}"
        self.n_ids += 1
        return pid

    def dotted_cells(self, tiles) -> list[tuple[int, int]]:
        out = []
        for t in tiles.values():
            if t.kind == "dotted":
                out += self.g.node_cells(t.node)
        return out

    def photo_grid(self, view: CameraView, tiles: dict):
        """(a0, b0, cols, rows) when the floor state shows the camera exactly one valid grid, else None."""
        cells = self.dotted_cells(tiles)
        if not cells:
            return None
        c = np.array(cells)
        sn = view.seen_at(c[:, 0], c[:, 1])
        fl = view.full_at(c[:, 0], c[:, 1])
        if np.any(sn & ~fl):
            return None
        c = c[fl]
        if not len(c):
            return None
        a0, b0 = c.min(axis=0)
        a1, b1 = c.max(axis=0)
        cols, rows = int(a1 - a0 + 1), int(b1 - b0 + 1)
        if cols < self.opt.min_cols or rows < self.opt.min_rows or len(set(map(tuple, c))) != cols * rows:
            return None
        return int(a0), int(b0), cols, rows

    def is_stray(self, view: CameraView, tile: _Tile, allowed: AbstractSet) -> bool:
        if tile.kind != "dotted":
            return False
        for a, b in self.g.node_cells(tile.node):
            if view.seen_at(a, b) and (a, b) not in allowed:
                return True
        return False

    def counts(self, tiles) -> dict:
        c = {k: 0 for k in TILE_KINDS}
        for t in tiles:
            c[t.kind] += 1
        return c

    def connected_from(self, kept: list, new_order: list) -> list | None:
        """Laying order of ``new_order`` nodes so each touches a kept or earlier one, or None."""
        if not kept:
            return list(new_order) if not self.steps else None
        have = set(kept)
        todo = list(new_order)
        order = []
        progress = True
        while todo and progress:
            progress = False
            rest = []
            for n in todo:
                if any(self.g.adjoin(n, m) for m in have):
                    have.add(n)
                    order.append(n)
                    progress = True
                else:
                    rest.append(n)
            todo = rest
        return order if not todo else None

    # ---- Dijkstra costs
    def node_costs(
        self, view: CameraView, cluster_nodes: set, present: dict, reuse: bool, ban: Collection = ()
    ) -> np.ndarray:
        g = self.g
        cost = np.where(g.node_shape == 0, 1.0, self.opt.half_cost)
        seen_any = g.any_cell_of(view)
        cost = cost + np.where((g.node_shape == 0) & seen_any, self.opt.band_cost, 0.0)
        cost[~g.valid] = _BIG
        for n in cluster_nodes:
            sh, a, b = g.node_tile(n)
            cost[g.overlapping(sh, a, b)] = _BIG
        for n in cluster_nodes:
            cost[n] = 1.0
        if reuse:
            for t in present.values():
                if t.node in cluster_nodes:
                    if t.kind == "dotted":
                        cost[t.node] = _EPS_COST
                elif cost[t.node] < _BIG and not (t.kind == "dotted" and seen_any[t.node]):
                    cost[t.node] = _EPS_COST
        for n in ban:
            cost[n] = _BIG
        return cost

    def route(self, view, cluster_nodes, present, reuse):
        """Node path from a keepable present tile to a cluster tile (source first).

        Returns the path, None when no path exists, or "no_source" when every present tile is in
        the cluster's way (overlaps it, or is a blank where a dotted tile must go).
        """
        ban: set = set()
        for _ in range(6):
            cost = self.node_costs(view, cluster_nodes, present, reuse, ban)
            sources = [
                t.node
                for t in present.values()
                if (t.node in cluster_nodes and t.kind == "dotted")
                or (t.node not in cluster_nodes and cost[t.node] < _BIG / 2)
            ]
            if not sources:
                return "no_source"
            cl = np.array(sorted(cluster_nodes))
            d, pred = _shortest(self.g, cost, sources, cl)
            k = int(np.argmin(d[cl]))
            if not np.isfinite(d[cl[k]]) or d[cl[k]] >= _BIG / 2:
                return None
            path = [int(cl[k])]
            while pred[path[-1]] >= 0:
                path.append(int(pred[path[-1]]))
            path.reverse()
            # a shortest path may still fold onto itself: ban a node that overlaps an earlier one
            cells_owner: dict = {}
            bad = None
            for n in path:
                for c in self.g.node_cells(n):
                    if c in cells_owner and cells_owner[c] != n:
                        bad = n
                        break
                    cells_owner[c] = n
                if bad is not None:
                    break
            if bad is None:
                return path
            ban.add(bad)
        return None

    # ---- transitions
    def shows(self, target: _Target, tiles: dict) -> bool:
        """True when the floor state shows every camera of the target exactly its grid."""
        return all(self.photo_grid(self.views[c], tiles) == tuple(gr[:4]) for c, gr in target.grids.items())

    def photo_step(self, target: _Target, tiles: dict, order: list) -> _Step:
        return _Step(tiles, order, list(target.grids), dict(target.grids))

    def simulate(self, name: str, cand: GridCandidate):
        """Steps (list of _Step) taking the floor from the present state to a photo of ``cand``, or None."""
        g = self.g
        target = _Target(
            cluster=tuple(g.nid("full", a, b) for a, b in cand.tiles),
            cells=frozenset((cand.a0 + x, cand.b0 + y) for x in range(cand.cols) for y in range(cand.rows)),
            view=self.views[name],
            grids={name: (cand.a0, cand.b0, cand.cols, cand.rows, cand.quality)},
        )
        return self.simulate_target(target)

    def simulate_target(self, target: _Target):
        """Steps (list of _Step) taking the floor from the present state to the photos of ``target``, or None."""
        view = target.view
        g, opt, inv = self.g, self.opt, self.inv
        cluster = list(target.cluster)
        cluster_set = set(cluster)
        present = dict(self.present)
        out: list[_Step] = []
        n_total = sum(inv.values())
        ids = _IdSource(self.n_ids)
        if not present:
            tiles = {}
            for n in cluster:
                pid = ids.next()
                tiles[pid] = _Tile(pid, "dotted", n)
            st = self.photo_step(target, tiles, list(tiles))
            if not self.shows(target, tiles):
                return None
            return [st], ids
        failed_finals = 0
        ahead: list | None = None  # the rest of a long bridge's route, followed leap after leap
        for _leap in range(400):
            path = ahead if ahead is not None else self.route(view, cluster_set, present, opt.reuse)
            ahead = None
            if path is None:
                return None
            if isinstance(path, str):
                st = self._escape(view, cluster_set, present, ids)
                if st is None:
                    return None
                out.append(st)
                present = st.tiles
                continue
            by_node = {t.node: t for t in present.values()}
            if not opt.reuse:
                keep_nodes = [path[0]]
            else:
                keep_nodes = [n for n in path if n in by_node and (n not in cluster_set or by_node[n].kind == "dotted")]
                # dotted tiles already lying where the grid needs them stay (never lift and re-lay a
                # tile at the same pose)
                keep_nodes += [
                    n for n in cluster if n in by_node and by_node[n].kind == "dotted" and n not in keep_nodes
                ]
            new_nodes = [n for n in path if n not in keep_nodes] + [
                n for n in cluster if n not in path and n not in keep_nodes
            ]
            kept = [by_node[n] for n in keep_nodes]
            n_need = len(new_nodes) + len(kept)
            if n_need <= n_total:
                res = self._final(target, present, kept, new_nodes, cluster_set, ids)
                if res is not None:
                    return out + res, ids
                failed_finals += 1
                if failed_finals > 2 or all(n in cluster_set for n in new_nodes):
                    return None  # leaping on would not change what the photo lacks
            # leap: keep the frontier, lay route nodes ahead of it as the stock allows
            first_new = next((k for k, n in enumerate(path) if n not in keep_nodes), None)
            if first_new is None or first_new == 0:
                return None
            frontier = path[first_new - 1]
            ahead_kept = [n for n in path[first_new:] if n in keep_nodes]
            kept = [by_node[frontier]] + [by_node[n] for n in ahead_kept]
            stock = {k: inv[k] for k in TILE_KINDS}
            for t in kept:
                stock[t.kind] -= 1
            route_new = [n for n in path[first_new:] if n not in keep_nodes]
            reserve = max(0, n_total - len(cluster) - 1)
            # stop where the photo step can lay the rest: by count (the old rule), and by kind where
            # the count alone leaves more than the stock left beside the grid's dotted tiles can
            # lay (a grid taking every dotted tile leaves only blanks and halves for the last
            # stretch: the frontier must come that close, however many leaps that takes)
            budget = max(1, len(route_new) - reserve, self._final_start(route_new, cluster_set, len(cluster)) + 1)
            laid: list[_Tile] = []
            for n in route_new:
                if len(laid) >= budget:
                    break
                kind = self._kind_for_shape(int(g.node_shape[n]), stock, prefer="dotted")
                if kind is None:
                    break
                stock[kind] -= 1
                laid.append(_Tile(ids.next(), kind, n))
            if not laid:
                return None
            self._spare_the_dots(laid, stock, cluster_set, len(cluster))
            order = self.connected_from([t.node for t in kept], [t.node for t in laid])
            if order is None:
                return None
            tiles = {t.pid: t for t in kept}
            laid_by_node = {t.node: t for t in laid}
            tiles.update({laid_by_node[n].pid: laid_by_node[n] for n in order})
            out.append(_Step(tiles, [laid_by_node[n].pid for n in order], [], {}))
            present = tiles
            # a long bridge: the shortest route from the tile just laid is the rest of this one (no
            # need to search it again for every leap); the last stretch is searched afresh
            if len(route_new) - len(laid) > _LONG_BRIDGE_LEAPS * n_total:
                ahead = path[path.index(laid[-1].node) :]
        return None

    def _final_start(self, route_new: list, cluster_set: AbstractSet, n_cluster: int) -> int:
        """Index into ``route_new`` (a leap's route, ending in the grid's tiles) of the farthest
        frontier from which the photo step can lay the rest of the route by kind: the frontier
        and every route tile after it out of the stock left once the grid has its ``n_cluster``
        dotted tiles (full tiles dotted or blank, half tiles of their own kind)."""
        g = self.g
        left = {k: self.inv[k] for k in TILE_KINDS}
        left["dotted"] -= n_cluster
        start = len(route_new)
        for k in range(len(route_new) - 1, -1, -1):
            n = route_new[k]
            if n in cluster_set:
                continue
            kind = self._kind_for_shape(int(g.node_shape[n]), left, prefer="blank")
            if kind is None:
                break
            left[kind] -= 1
            start = k
        return start

    def _spare_the_dots(self, laid: list, stock: dict, cluster_set: AbstractSet, n_cluster: int) -> None:
        """Make a leap's last tile (its frontier, the one kept into the next step) blank when the
        grid needs every dotted tile: a dotted frontier would leave the grid one short. Takes a
        blank from the stock or swaps kinds with a blank laid earlier in the leap (same count)."""
        last = laid[-1]
        if last.kind != "dotted" or last.node in cluster_set or self.inv["dotted"] - n_cluster >= 1:
            return
        if int(self.g.node_shape[last.node]) != 0:
            return
        if stock["blank"] > 0:
            stock["blank"] -= 1
            stock["dotted"] += 1
            last.kind = "blank"
            return
        for t in laid[:-1]:
            if t.kind == "blank":
                t.kind, last.kind = "dotted", "blank"
                return

    def no_chain_reason(self, view: CameraView, cands: Sequence[GridCandidate]) -> str:
        """Why no chain of tiles was laid to any grid of ``cands`` (the camera of ``view``), judged
        from the present floor and the camera's smallest grid: the reason names what is short
        (a passage's half tiles, the tiles left beside its grid) only where
        the route into the grid shows it, else the counts it had to work with."""
        g, inv = self.g, self.inv
        cand = min(cands, key=lambda c: (len(c.tiles), -c.quality))
        n_grid = len(cand.tiles)
        left = {k: inv[k] for k in TILE_KINDS}
        left["dotted"] -= n_grid
        head = f"no chain of tiles could be laid to its grid (it takes {n_grid} of the {inv['dotted']} dotted tiles)"
        if sum(left.values()) == 0:
            return f"{head}: no tile is left to tie it to the chain; add blank tiles or re-aim the camera"
        cluster = {g.nid("full", a, b) for a, b in cand.tiles}
        path = self.route(view, cluster, self.present, self.opt.reuse) if self.present else None
        if not isinstance(path, list):
            return f"{head}: no route of tiles reaches it from the tiles laid before; check the walls and doorways"
        for shape_idx, kind in ((1, "half_length"), (2, "half_width")):
            run = best = 0
            for n in path:
                run = run + 1 if int(g.node_shape[n]) == shape_idx else 0
                best = max(best, run)
            # a leap keeps its last half tile and lays the next ahead of it: a passage is walked with
            # two half tiles of its kind however long it is, and stops a single one after its first tile
            if best > inv[kind] and inv[kind] < 2:
                return (
                    f"{head}: its route crosses a passage of {best} {kind} tiles in a row, which a leap walks "
                    f"only with two of them, and the inventory has {inv[kind]}; add half tiles or re-aim the camera"
                )
        return (
            f"{head} with the tiles left beside it ({left['dotted']} dotted, {left['blank']} blank, "
            f"{left['half_length']} half-length, {left['half_width']} half-width); add tiles or re-aim the camera"
        )

    def _escape(self, view, cluster_set, present, ids):
        """Transit step when every present tile lies where the new grid goes: keep one of them,
        lift the others and lay one tile against it outside the grid's tiles."""
        g = self.g
        cost = self.node_costs(view, cluster_set, {}, False)
        for t in present.values():
            stock = {k: self.inv[k] for k in TILE_KINDS}
            stock[t.kind] -= 1
            for m in g.neighbours(t.node):
                m = int(m)
                if cost[m] >= _BIG / 2 or m in cluster_set:
                    continue
                kind = self._kind_for_shape(int(g.node_shape[m]), stock, prefer="blank")
                if kind is None:
                    continue
                nt = _Tile(ids.next(), kind, m)
                return _Step({t.pid: t, nt.pid: nt}, [nt.pid], [], {})
        return None

    def _kind_for_shape(self, shape_idx: int, stock: dict, prefer: str = "dotted") -> str | None:
        if shape_idx == 1:
            return "half_length" if stock["half_length"] > 0 else None
        if shape_idx == 2:
            return "half_width" if stock["half_width"] > 0 else None
        other = "blank" if prefer == "dotted" else "dotted"
        if stock[prefer] > 0:
            return prefer
        if stock[other] > 0:
            return other
        return None

    def _final(self, target: _Target, present, kept, new_nodes, cluster_set, ids):
        """The last transition: direct (blanks in the view) or via a transit step and a lift."""
        view, grid_cells = target.view, target.cells
        # ---- option A: one step, tiles the camera sees are blank or half
        strays = [t for t in kept if t.node not in cluster_set and self.is_stray(view, t, grid_cells)]
        kept_a = [t for t in kept if t not in strays]
        new_a = list(new_nodes) + [t.node for t in strays]
        res = self._build(view, kept_a, new_a, cluster_set, present, grid_cells, strict=True, ids=ids)
        if res is not None:
            tiles, order = res
            if self.shows(target, tiles):
                return [self.photo_step(target, tiles, order)]
        # ---- option B: transit step with any kinds, then lift the tiles the camera would see
        res = self._build(view, kept, list(new_nodes), cluster_set, present, grid_cells, strict=False, ids=ids)
        if res is None:
            return None
        tiles, order = res
        photo = {pid: t for pid, t in tiles.items() if t.node in cluster_set or not self.is_stray(view, t, grid_cells)}
        if not self.shows(target, photo):
            return None
        if len(photo) == len(tiles):
            return [self.photo_step(target, tiles, order)]
        return [_Step(tiles, order, [], {}), self.photo_step(target, photo, [])]

    def _build(self, view, kept, new_nodes, cluster_set, present, grid_cells, strict: bool, ids):
        g, inv, opt = self.g, self.inv, self.opt
        stock = {k: inv[k] for k in TILE_KINDS}
        for t in kept:
            stock[t.kind] -= 1
        if any(v < 0 for v in stock.values()):
            return None
        kinds = {}
        # cluster first (dotted), then tiles in view (blank in strict mode), then the rest
        cl_new = [n for n in new_nodes if n in cluster_set]
        rest = [n for n in new_nodes if n not in cluster_set]
        stock["dotted"] -= len(cl_new)
        if stock["dotted"] < 0:
            return None
        for n in cl_new:
            kinds[n] = "dotted"
        in_view = []
        other = []
        for n in rest:
            if int(g.node_shape[n]) == 0 and any(
                view.seen_at(a, b) and (a, b) not in grid_cells for a, b in g.node_cells(n)
            ):
                in_view.append(n)
            else:
                other.append(n)
        for n in in_view:
            if strict:
                if stock["blank"] <= 0:
                    return None
                kinds[n] = "blank"
                stock["blank"] -= 1
        for n in other + ([] if strict else in_view):
            k = self._kind_for_shape(int(g.node_shape[n]), stock, prefer="blank" if n in in_view else "dotted")
            if k is None:
                return None
            kinds[n] = k
            stock[k] -= 1
        tiles = {t.pid: t for t in kept}
        order_nodes = self.connected_from([t.node for t in kept], list(new_nodes))
        if order_nodes is None:
            return None
        new_tiles = {}
        for n in order_nodes:
            pid = ids.next()
            new_tiles[n] = _Tile(pid, kinds[n], n)
        # extras: present tiles in nobody's way, kept while the stock allows
        if opt.keep_extras and opt.reuse:
            used_cells = set()
            for t in list(tiles.values()) + list(new_tiles.values()):
                used_cells.update(g.node_cells(t.node))
            kept_ids = {t.pid for t in kept}
            for t in present.values():
                if t.pid in kept_ids or stock[t.kind] <= 0:
                    continue
                cells = g.node_cells(t.node)
                if any(c in used_cells for c in cells):
                    continue
                if t.kind == "dotted" and any(view.seen_at(a, b) for a, b in cells):
                    continue  # would be a stray dot (or lifted right away)
                tiles[t.pid] = t
                used_cells.update(cells)
                stock[t.kind] -= 1
        for n in order_nodes:
            tiles[new_tiles[n].pid] = new_tiles[n]
        return tiles, [new_tiles[n].pid for n in order_nodes]

    def commit(self, steps: list, ids) -> None:
        self.steps.extend(steps)
        self.n_ids = ids.n

    def try_merge(self, new_steps: list) -> bool:
        """Fold a one-step transition into the current step when all its photos stay valid."""
        if not self.opt.merge or len(new_steps) != 1 or len(self.steps) < 1:
            return False
        cur = self.steps[-1]
        st = new_steps[0]
        if not cur.cameras:
            return False
        removed = set(cur.tiles) - set(st.tiles)
        if removed & set(cur.new):
            return False
        for cam, grid in cur.grids.items():
            if self.photo_grid(self.views[cam], st.tiles) != grid[:4]:
                return False
        # the merged step must still be tied to the step before it
        if len(self.steps) >= 2:
            prev = self.steps[-2].tiles
            kept = [t.node for pid, t in st.tiles.items() if pid in prev]
            new = [t.node for pid, t in st.tiles.items() if pid not in prev]
            if not kept:
                return False
            order_nodes = self.connected_from(kept, new)
            if order_nodes is None:
                return False
            pid_of = {t.node: pid for pid, t in st.tiles.items()}
            order = [pid_of[n] for n in order_nodes]
        else:
            order = [pid for pid in cur.new if pid in st.tiles] + st.new
        cur.tiles = st.tiles
        cur.new = order
        cur.cameras += [c for c in st.cameras if c not in cur.cameras]
        cur.grids.update(st.grids)
        return True


class _IdSource:
    def __init__(self, n: int):
        self.n = n

    def next(self) -> str:
        pid = f"t{self.n:02d}"
        self.n += 1
        return pid
