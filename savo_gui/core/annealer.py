"""The SAVO annealer, driven chunk by chunk by the CLI, the GUI and ensemble workers.

>>> ann = Annealer(tissue, root_mm=(-14, 3, -21), params=Params(n_end=256, steps=10**6), seed=1)
>>> while not ann.done:
...     report = ann.run(100_000)      # numba, GIL released
>>> tree = ann.best_tree()

Determinism: the same tissue, root, parameters and seed give a bit-identical tree, however the
run is cut into chunks and whether or not it was stopped and resumed from a checkpoint: the
RNG state, temperature and every array are saved, and the running cost sums are
resynchronised from a full recomputation only at fixed steps (multiples of
``checkpoint_every_steps``), never at arbitrary stop points.
"""

from __future__ import annotations

import hashlib
import io
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from ..model.forest import ROOT_NAME, Forest, Inlet, check_inlets
from ..model.tree import VascularTree
from . import forest as F
from . import kernels as K
from . import loop as L
from .atomic import atomic_write
from .cco import constructive_tree, grow_tree, supply_centres
from .params import ParamError, Params
from .registry import MOVE_NAMES as REGISTRY_MOVE_NAMES
from .registry import MOVES, N_KINDS, PAPER_MOVE_NAMES
from .rng import new_state
from .state import (
    CacheArrays,
    TreeArrays,
    make_grid,
    make_physics,
    maximally_asymmetric_tree,
    new_cache,
)
from .tissue import Tissue
from .topology import stationary_topology
from .warmstart import check_initial

__all__ = [
    "Annealer",
    "ChunkReport",
    "Costs",
    "Supply",
    "CheckpointError",
    "RootError",
    "MOVE_NAMES",
    "ALL_MOVE_NAMES",
]

#: the paper's move kinds (always reported)
MOVE_NAMES = PAPER_MOVE_NAMES
#: every move kind, as the kernels number them; the options' are reported when their weight > 0
ALL_MOVE_NAMES = REGISTRY_MOVE_NAMES
#: 2: named scalars and per-kind counters; 1 (read and migrated): numbered slots
CHECKPOINT_FORMAT = 2
#: the integer slots of a format-1 checkpoint's ``xs``, in order (17 slots before the options
#: existed, 23 after: their 3 proposal then 3 acceptance counters)
_FORMAT1_XS = ("step", "C_s", "best_C_s", "best_step", "at_best", "steps_total")
_FORMAT1_N_DIRTY = 16


#: chunk reports count the supply (a pass over the grid) once this many steps per grid voxel
#: have passed since the last count (Annealer.supply_every_steps)
SUPPLY_STEPS_PER_VOXEL = 0.25


class CheckpointError(RuntimeError):
    """A checkpoint cannot be used; the message names the file and what is wrong."""


class RootError(ValueError):
    """The root position cannot be used."""


@dataclass(frozen=True)
class Costs:
    """The four cost terms (SI) and their weighted total, with the weights used.

    C_w (pumping) and C_v (the metabolic upkeep of the blood volume) are powers in W; C_v is
    ``m_b`` (W/m^3) times the blood volume, so that volume is known when ``m_b`` is given."""

    c_w: float
    c_v: float
    c_o: float
    c_s: int
    a_wv: float
    a_o: float
    a_s: float
    #: the metabolic cost of blood (W/m^3) C_v was computed with; 0: not given
    m_b: float = 0.0

    @property
    def total(self) -> float:
        return self.a_wv * (self.c_w + self.c_v) + self.a_o * self.c_o + self.a_s * self.c_s

    @property
    def blood_volume_ml(self) -> float | None:
        """The tree's blood volume (ml), C_v / m_b; None without ``m_b``."""
        return self.c_v / self.m_b * 1e6 if self.m_b > 0 else None

    def weighted(self) -> dict[str, float]:
        return {
            "A_wv(C_w+C_v)": self.a_wv * (self.c_w + self.c_v),
            "A_o C_o": self.a_o * self.c_o,
            "A_s C_s": self.a_s * self.c_s,
        }

    def as_dict(self) -> dict:
        return {
            "C_w": self.c_w,
            "C_v": self.c_v,
            "C_s": int(self.c_s),
            "C_o": self.c_o,
            "total": self.total,
            "A_wv": self.a_wv,
            "A_o": self.a_o,
            "A_s": self.a_s,
        }


@dataclass(frozen=True)
class Supply:
    """How the terminals' supply spheres cover the tissue: the two parts of C_s (paper, Blood
    Supply Penalty), C_s = 10 ``uncovered_voxels`` + the sum of (b - 1)^2 over the voxels
    held by b >= 2 spheres (``overlap_voxels`` of them)."""

    tissue_voxels: int
    uncovered_voxels: int
    overlap_voxels: int


@dataclass
class ChunkReport:
    step: int
    steps_total: int
    temperature: float
    current: Costs
    best: Costs
    best_step: int
    proposed: dict[str, int]
    accepted: dict[str, int]
    seconds: float
    steps_per_second: float
    done: bool
    #: the current tree's supply, counted from the engine's sphere counts after the chunk; None
    #: after the chunks that do not count it (see Annealer.supply_every_steps)
    supply: Supply | None = None
    #: the tree's number of terminals (N_end)
    n_end: int = 0

    @property
    def acceptance(self) -> dict[str, float | None]:
        return {
            k: (self.accepted[k] / self.proposed[k] if self.proposed[k] else None)
            for k in self.proposed
        }


class Annealer:
    """Simulated Annealing Vascular Optimisation of one tree in one tissue.

    Parameters
    ----------
    tissue : Tissue
    root_mm : (3,) world RAS position of the fixed inlet, mm (None when ``inlets`` are given)
    params : Params
    seed : int
        Seeds everything random (initial tree and anneal).
    inlets : sequence of :class:`~savo_gui.model.forest.Inlet`, optional
        Several inlets, one tree each (a forest, :mod:`savo_gui.core.forest`); ``root_mm`` is
        the one inlet named ``"root"``, the paper's tree.
    initial : TreeArrays, optional
        Start from this tree instead of building one (a warm start: engine order, metres, as
        :func:`savo_gui.core.warmstart.engine_tree` makes it from any tree). ``params.n_end``
        must be its terminal count and ``root_mm`` its inlet (a WarmStartError otherwise);
        ``init_tree`` and the initial tree's parameters are then unused.
    """

    def __init__(
        self,
        tissue: Tissue,
        root_mm,
        params: Params,
        seed: int = 0,
        *,
        inlets=None,
        initial: TreeArrays | None = None,
        _state: dict | None = None,
    ):
        self.tissue = tissue
        self.params = params.validate()
        self.seed = int(seed)
        if inlets is None:
            if root_mm is None:
                raise RootError("give a root or at least one inlet")
            inlets = (Inlet(ROOT_NAME, np.asarray(root_mm, dtype=np.float64).reshape(3)),)
        #: the inlets, in engine order (inlet k is node k)
        self.inlets: tuple[Inlet, ...] = check_inlets(inlets)
        self.n_inlets = len(self.inlets)
        #: the first inlet's position (the root of a one-inlet run), mm
        self.root_mm = np.asarray(self.inlets[0].xyz_mm, dtype=np.float64)
        self.grid = make_grid(tissue)
        self.n_end = params.n_end
        if self.n_end < 2 * self.n_inlets:
            raise ParamError(
                f"{self.n_inlets} inlets need at least {2 * self.n_inlets} terminals "
                f"(N_end is {self.n_end})"
            )
        self.phys = make_physics(tissue, params, self.n_inlets, [i.prescribed for i in self.inlets])
        #: terminal count of each inlet's tree kept by the anneal (-1: free)
        self.prescribed_counts = F.prescribed_counts(
            self.inlets, self.n_end, self.phys.f_term * 6e7
        )
        self._check_root()
        if _state is not None:
            self._restore(_state)
        elif initial is not None:
            self._initialise_from(initial)
        else:
            self._initialise()
        self._last_wall = None
        #: the step of the last supply count (None: none yet in this process)
        self._supply_step: int | None = None

    # ------------------------------------------------------------------ setup
    def _check_root(self):
        for inlet in self.inlets:
            ijk = self.tissue.world_mm_to_voxel(np.asarray(inlet.xyz_mm))
            if not self.tissue.contains_index(ijk):
                lo, hi = self.tissue.bounds_mm
                what = "root" if self.n_inlets == 1 else f"inlet {inlet.name}"
                raise RootError(
                    f"{what} ({', '.join(f'{v:g}' for v in inlet.xyz_mm)}) mm lies outside the "
                    f"tissue volume, which spans x {lo[0]:.1f}..{hi[0]:.1f}, y {lo[1]:.1f}.."
                    f"{hi[1]:.1f}, z {lo[2]:.1f}..{hi[2]:.1f} mm; pick a point inside it"
                )

    def _initialise(self):
        p = self.params
        n_end = self.n_end
        rng = new_state(np.random.SeedSequence([self.seed, 0x5A70]))
        gen = np.random.default_rng(np.random.SeedSequence([self.seed, 0x1417]))
        from .cco import check_terminals_fit

        check_terminals_fit(self.tissue, n_end)  # either initial tree: a ParamError
        if self.n_inlets > 1:
            self._initialise_forest(rng, gen)
            return
        if p.init_tree == "constructive":
            self._initialise_constructive(rng, gen)
            return
        if p.init_topology == "swaps":
            tree = maximally_asymmetric_tree(n_end)  # (1) the paper's chain, swapped in (4)
        else:
            tree = stationary_topology(n_end, rng)  # (1) + (4) in one exact draw
        n = tree.parent.size
        tree.pos[0] = self.root_mm * 1e-3
        # (2) bifurcations at random places in the tissue's bounding box (world axes)
        tis = np.argwhere(self.tissue.labels > 0).astype(np.float64)
        centres = self.tissue.voxel_to_world_mm(tis)
        lo = centres.min(axis=0) * 1e-3
        hi = centres.max(axis=0) * 1e-3
        nb = n_end - 1
        pts = np.empty((0, 3))
        while len(pts) < nb:  # rejection keeps them inside the grid for oblique grids
            cand = lo + (hi - lo) * gen.random((2 * (nb - len(pts)) + 8, 3))
            idx = self.tissue.world_mm_to_voxel(cand * 1e3)
            ok = np.all(idx >= -0.5, axis=1) & np.all(
                idx <= np.asarray(self.tissue.shape) - 0.5, axis=1
            )
            pts = np.vstack([pts, cand[ok]])
        tree.pos[1:n_end] = pts[:nb]
        # (3) terminals uniformly inside tissue: a random tissue voxel, a random point in it
        pick = gen.integers(0, len(tis), size=n_end)
        jitter = gen.random((n_end, 3)) - 0.5
        tree.pos[n_end:] = self.tissue.voxel_to_world_mm(tis[pick] + jitter * 0.999999) * 1e-3
        # (4) randomise the topology
        t0 = time.perf_counter()
        if p.init_topology == "swaps":
            n_swaps = int(round(p.init_swaps_per_node * (n - 1)))
            K.random_swaps(tree, rng, n_swaps)
        self.init_seconds = time.perf_counter() - t0
        self._start(tree, rng)

    def _initialise_from(self, tree: TreeArrays):
        """A warm start from ``tree`` (a copy; the anneal's RNG as for any new run)."""
        check_initial(tree, self.n_end, np.array([i.xyz_mm for i in self.inlets]) * 1e-3)
        dtypes = (np.int32, np.int32, np.float64, np.int32)  # TreeArrays' fields
        t = TreeArrays(*(np.array(a, dtype=d, order="C") for a, d in zip(tree, dtypes)))
        self.init_seconds = 0.0
        self._start(t, new_state(np.random.SeedSequence([self.seed, 0x5A70])))

    def _initialise_constructive(self, rng, gen):
        """Terminals at supply-sphere centres joined CCO-like (savo_gui.core.cco)."""
        t0 = time.perf_counter()
        tree, _ = constructive_tree(
            self.tissue, self.root_mm * 1e-3, self.params, self.grid, self.phys, gen
        )
        self.init_seconds = time.perf_counter() - t0
        self._start(tree, rng)

    def _initialise_forest(self, rng, gen):
        """Several inlets: the terminals placed as for one tree, split between the inlets
        (:func:`core.forest.assign_terminals`: prescribed inlets their share, nearest first;
        the rest to the nearest free inlet), one tree grown per inlet by the chosen initial
        tree's method, assembled into one forest (docs/engine.md, "Several inlets")."""
        p = self.params
        n_end = self.n_end
        t0 = time.perf_counter()
        tis = np.argwhere(self.tissue.labels > 0).astype(np.float64)
        if p.init_tree == "constructive":
            terms = supply_centres(self.tissue, p, n_end, gen)
        else:
            pick = gen.integers(0, len(tis), size=n_end)
            jitter = gen.random((n_end, 3)) - 0.5
            terms = self.tissue.voxel_to_world_mm(tis[pick] + jitter * 0.999999) * 1e-3
        inlet_m = np.array([i.xyz_mm for i in self.inlets]) * 1e-3
        owner = F.assign_terminals(terms, inlet_m, self.prescribed_counts)
        centres = self.tissue.voxel_to_world_mm(tis)
        lo = centres.min(axis=0) * 1e-3
        hi = centres.max(axis=0) * 1e-3
        trees = []
        for k in range(self.n_inlets):
            mine = terms[owner == k]
            m = len(mine)
            if m == 1:
                t = TreeArrays(
                    np.array([-1, 0], np.int32),
                    np.array([[1, -1], [-1, -1]], np.int32),
                    np.vstack([inlet_m[k], mine]),
                    np.array([1, 1], np.int32),
                )
            elif p.init_tree == "constructive":
                t = TreeArrays(
                    np.full(2 * m, -1, np.int32),
                    np.full((2 * m, 2), -1, np.int32),
                    np.zeros((2 * m, 3)),
                    np.zeros(2 * m, np.int32),
                )
                t.pos[0] = inlet_m[k]
                t.pos[m:] = mine
                order = (m + gen.permutation(m)).astype(np.int64)
                grow_tree(t, self.grid, self.phys.tables, p.a_wv, p.a_o, order,
                          int(p.cco_candidates))  # fmt: skip
            else:
                if p.init_topology == "swaps":
                    t = maximally_asymmetric_tree(m)
                    K.random_swaps(t, rng, int(round(p.init_swaps_per_node * (2 * m - 1))))
                else:
                    t = stationary_topology(m, rng)
                t.pos[0] = inlet_m[k]
                t.pos[1:m] = self._random_points_in_box(gen, lo, hi, m - 1)
                t.pos[m:] = mine
            trees.append(t)
        tree = F.assemble(trees)
        self.init_seconds = time.perf_counter() - t0
        self._start(tree, rng)

    def _random_points_in_box(self, gen, lo, hi, count):
        """``count`` points uniform in the world box [lo, hi] (m) that lie inside the grid."""
        pts = np.empty((0, 3))
        while len(pts) < count:
            cand = lo + (hi - lo) * gen.random((2 * (count - len(pts)) + 8, 3))
            idx = self.tissue.world_mm_to_voxel(cand * 1e3)
            ok = np.all(idx >= -0.5, axis=1) & np.all(
                idx <= np.asarray(self.tissue.shape) - 0.5, axis=1
            )
            pts = np.vstack([pts, cand[ok]])
        return pts[:count]

    def _start(self, tree: TreeArrays, rng):
        """Set up the caches, sums, neighbour table and schedule of a new run at step 0."""
        p = self.params
        n = tree.parent.size
        self.tree = tree
        self.cache = new_cache(n, self.tissue.shape)
        self.best = tree.copy()
        self.dirty = np.zeros(2 * n, np.int32)
        self.rng = rng
        self.fs = np.zeros(K.N_FS)
        self.xs = np.zeros(K.N_XS, np.int64)
        self.counts = np.zeros((len(K.COUNT_NAMES), N_KINDS), np.int64)
        self.fs[K.F_T] = p.t_init
        self.fs[K.F_ALPHA] = p.alpha
        self.xs[K.X_STEPS_TOTAL] = p.steps
        self._resync()
        self.xs[K.X_ATBEST] = 1
        self.fs[K.F_BCW : K.F_BCO + 1] = self.fs[K.F_CW : K.F_CO + 1]
        # the exclusion ceiling is the initial tree's own C_o, as the engine sums it
        self.fs[K.F_COMAX] = self.fs[K.F_CO] if p.exclusion_ceiling == "initial" else np.inf
        self.xs[K.X_BCS] = self.xs[K.X_CS]
        self.xs[K.X_BSTEP] = 0
        self.knn = self._neighbours() if p.w_swap_local > 0 else _NO_KNN
        self.probe = None
        if p.t_schedule == "measured":
            self._measure_schedule()

    # ------------------------------------------------------------------ options' state
    def _neighbours(self) -> np.ndarray:
        """Each node's ``knn_k`` nearest other nodes (not the inlet), from the current positions.

        Row 0 (the inlet) is unused. Ties are broken by scipy's kd-tree deterministically."""
        n_in = self.n_inlets
        k = min(self.params.knn_k, self.tree.parent.size - n_in - 1)
        pts = self.tree.pos[n_in:]
        _, idx = cKDTree(pts).query(pts, k=k + 1)
        idx = np.asarray(idx).reshape(len(pts), k + 1)
        table = np.zeros((self.tree.parent.size, k), np.int32)
        own = np.arange(len(pts))[:, None]
        for r in range(len(pts)):  # drop the node itself wherever the kd-tree listed it
            row = idx[r][idx[r] != own[r]][:k]
            table[r + n_in] = row + n_in
        return table

    @property
    def knn_rebuild_every(self) -> int:
        """Steps between rebuilds of the local-swap neighbour table (0: no table)."""
        if self.params.w_swap_local <= 0:
            return 0
        return max(1, int(round(self.params.knn_rebuild_steps_per_node * self.n_end)))

    def _measure_schedule(self):
        """T_init from the run's own pumping-move cost changes, then geometric cooling to
        ``t_final_ratio`` T_init over the run (``Params.t_schedule = "measured"``).

        ``t_probe_moves`` proposals of the non-terminal move kinds (by their weights) are
        evaluated on the initial tree and never kept, with an RNG of their own; T_init is the
        temperature at which the median uphill change of the pumping term ``A_wv (C_w + C_v)``
        is accepted with probability ``t_init_accept``:
        ``T_init = -median(dC_wv > 0) / ln(t_init_accept)`` (White 1984 and Johnson et al.
        1989 set T_init from the spread of the cost changes). The exclusion term is left out:
        A_o C_o acts as a constraint (paper, Cost Function), and its changes in a random tree
        are thousands of times the pumping term's, which would set T where pumping is noise.
        """
        p = self.params
        w = np.asarray(p.kind_weights)
        pumping = sum(wk for wk, m in zip(w, MOVES) if not m.changes_supply)
        if pumping <= 0:
            raise ValueError(
                "t_schedule 'measured' needs a move kind that changes the pumping cost "
                "(a bifurcation move or a swap) with a weight above 0"
            )
        dc = np.empty((p.t_probe_moves, 2))
        prng = new_state(np.random.SeedSequence([self.seed, 0x7E3]))
        L.probe_deltas(
            self.tree, self.grid, self.cache, self.phys.tables, self.phys.ps, prng, self.knn,
            self.n_end, p.t_probe_moves, dc,
        )  # fmt: skip
        wv = dc[:, 0][np.isfinite(dc[:, 0])]
        up = wv[wv > 0]
        if up.size == 0:
            raise ValueError("no uphill pumping move among the probes: cannot set T_init")
        med = float(np.median(up))
        t0 = -med / np.log(p.t_init_accept)
        self.probe = {
            "uphill_median": med,
            "uphill_fraction": float(up.size / max(wv.size, 1)),
            "t_init": float(t0),
        }
        self.fs[K.F_T] = t0
        self.fs[K.F_ALPHA] = np.exp(np.log(p.t_final_ratio) / p.steps) if p.steps > 0 else 1.0

    def _resync(self):
        """Recompute every cache and running sum from scratch (also re-derives nterm)."""
        ok = K.recount_nterm(self.tree.parent, self.tree.child, self.tree.nterm)
        if not ok:
            raise RuntimeError("tree is not connected: internal error")
        cw, cv, co, cs = K.rebuild_cache(
            self.tree, self.grid, self.cache, self.phys.tables, self.phys.ps, self.n_end
        )
        at_best = bool(self.xs[K.X_ATBEST])
        self.fs[K.F_CW] = cw
        self.fs[K.F_CV] = cv
        self.fs[K.F_CO] = co
        self.xs[K.X_CS] = cs
        if at_best:
            self.fs[K.F_BCW : K.F_BCO + 1] = self.fs[K.F_CW : K.F_CO + 1]
            self.xs[K.X_BCS] = cs

    # ------------------------------------------------------------------ running
    @property
    def step(self) -> int:
        return int(self.xs[K.X_STEP])

    @property
    def steps_total(self) -> int:
        return int(self.xs[K.X_STEPS_TOTAL])

    @property
    def done(self) -> bool:
        return self.step >= self.steps_total

    @property
    def best_step(self) -> int:
        """The step at which the best tree so far was found."""
        return int(self.xs[K.X_BSTEP])

    @property
    def temperature(self) -> float:
        return float(self.fs[K.F_T])

    def run(self, n_steps: int) -> ChunkReport:
        """Advance by up to ``n_steps`` (stopping at the schedule's end); report the chunk."""
        t0 = time.perf_counter()
        prop0, acc0 = self.counts.copy()
        remaining = min(int(n_steps), self.steps_total - self.step)
        every = self.params.checkpoint_every_steps
        rebuild = self.knn_rebuild_every
        while remaining > 0:
            take = min(remaining, every - (self.step % every))
            if rebuild:
                take = min(take, rebuild - (self.step % rebuild))
            L.anneal(
                self.tree,
                self.grid,
                self.cache,
                self.phys.tables,
                self.phys.ps,
                self.fs,
                self.xs,
                self.counts,
                self.best,
                self.dirty,
                self.rng,
                self.knn,
                take,
                self.n_end,
            )
            remaining -= take
            if self.step % every == 0:
                self._resync()
            if rebuild and self.step % rebuild == 0:
                self.knn = self._neighbours()
        self._sync_best()
        dt = time.perf_counter() - t0
        prop = self.counts[K.C_PROPOSED] - prop0
        acc = self.counts[K.C_ACCEPTED] - acc0
        steps = int(prop.sum())
        shown = [i for i, m in enumerate(MOVES) if m.paper or self.params.kind_weights[i] > 0]
        return ChunkReport(
            step=self.step,
            steps_total=self.steps_total,
            temperature=self.temperature,
            current=self.current_costs(),
            best=self.best_costs(),
            best_step=int(self.xs[K.X_BSTEP]),
            proposed={ALL_MOVE_NAMES[i]: int(prop[i]) for i in shown},
            accepted={ALL_MOVE_NAMES[i]: int(acc[i]) for i in shown},
            seconds=dt,
            steps_per_second=steps / dt if dt > 0 else 0.0,
            done=self.done,
            supply=self._chunk_supply(),
            n_end=self.n_end,
        )

    @property
    def supply_every_steps(self) -> int:
        """Steps between the supply counts of the chunk reports: a count reads every voxel of
        the grid (about 0.7 ns each, 0.2 ms for the demo's while the anneal runs), a step
        takes about 1 us, so at :data:`SUPPLY_STEPS_PER_VOXEL` steps per voxel the counts
        cost at most a few tenths of a percent of the run, whatever the grid."""
        return max(1, int(SUPPLY_STEPS_PER_VOXEL * self.grid.labels.size))

    def _chunk_supply(self) -> Supply | None:
        """The supply for a chunk report: counted after the first chunk, the last, and once
        :attr:`supply_every_steps` steps, or a tenth of the steps done if fewer, have passed
        since the last count (early in a run, while the supply changes fastest, after every
        chunk: some 60 counts in all before the steps' rule takes over); None otherwise."""
        last = self._supply_step
        if last is not None and not self.done:
            if self.step - last < min(self.supply_every_steps, last // 10):
                return None
        self._supply_step = self.step
        return self.supply()

    def supply(self) -> Supply:
        """The current tree's :class:`Supply`, read from the running sphere counts (no
        recomputation)."""
        tissue, unc, over = K.supply_counts(self.grid.labels, self.cache.bcount)
        return Supply(int(tissue), int(unc), int(over))

    def current_costs(self) -> Costs:
        return self._costs(self.fs[K.F_CW], self.fs[K.F_CV], self.fs[K.F_CO], self.xs[K.X_CS])

    def best_costs(self) -> Costs:
        return self._costs(self.fs[K.F_BCW], self.fs[K.F_BCV], self.fs[K.F_BCO], self.xs[K.X_BCS])

    def _costs(self, cw, cv, co, cs) -> Costs:
        p = self.params
        return Costs(float(cw), float(cv), float(co), int(cs), p.a_wv, p.a_o, p.a_s, p.m_b_w_per_m3)

    # ------------------------------------------------------------------ trees out
    def _model_tree(self, t: TreeArrays) -> VascularTree:
        """``t`` as the model tree (mm, ml/min; ids = engine node numbers)."""
        nterm = t.nterm.astype(np.int64)
        f = nterm * self.phys.f_term
        r = (f / self.phys.eps) ** (1.0 / self.params.gamma)
        return VascularTree(
            t.pos * 1e3,
            t.parent.astype(np.int64),
            r * 1e3,
            f * 6e7,
            ids=np.arange(t.parent.shape[0], dtype=np.int64),
            name="SAVO tree",
            meta={"format": "engine"},
        )

    def _sync_best(self):
        """Bring the lazily kept best tree up to date (no effect on the trajectory)."""
        L.snapshot_best(self.tree, self.best, self.dirty, self.xs)
        K.recount_nterm(self.best.parent, self.best.child, self.best.nterm)

    def _model_forest(self, t: TreeArrays) -> Forest:
        """``t`` as one model tree per inlet (mm, ml/min; ids = engine node numbers)."""
        if self.n_inlets == 1:
            return Forest.single(self._model_tree(t), self.inlets[0])
        nterm = t.nterm.astype(np.int64)
        f = nterm * self.phys.f_term
        r = (f / self.phys.eps) ** (1.0 / self.params.gamma)
        return Forest.from_node_table(
            self.inlets, t.parent, t.pos * 1e3, r * 1e3, f * 6e7, name="SAVO forest",
            meta={"format": "engine"},
        )  # fmt: skip

    def best_forest(self) -> Forest:
        """The best forest so far: one model tree per inlet (see :meth:`best_tree`)."""
        self._sync_best()
        return self._model_forest(self.best)

    def current_forest(self) -> Forest:
        """The forest the anneal is at now."""
        return self._model_forest(self.tree)

    def best_tree(self) -> VascularTree:
        """The best tree so far as the model tree (positions and radii in mm, flows in
        ml/min). Its nodes are in topological order; ``ids`` are the engine's node numbers
        (0 the inlet, 1..N_end-1 bifurcations, N_end..2N_end-1 terminals) and
        :meth:`~savo_gui.model.tree.VascularTree.node_table` gives the arrays in that order."""
        self._sync_best()
        return self._model_tree(self.best)

    def current_tree(self) -> VascularTree:
        """The tree the anneal is at now, as :meth:`best_tree`."""
        return self._model_tree(self.tree)

    def supply_coverage(self, best: bool = True) -> dict:
        """C_s and the tissue voxels no sphere supplies, recomputed from scratch for the best
        (or the current) tree: ``{"C_s": int, "uncovered_voxels": int}``."""
        t = self.best_arrays() if best else self.tree.copy()
        K.recount_nterm(t.parent, t.child, t.nterm)
        cache = new_cache(t.parent.size, self.tissue.shape)
        _, _, _, cs = K.rebuild_cache(
            t, self.grid, cache, self.phys.tables, self.phys.ps, self.n_end
        )
        _, unc, _ = K.supply_counts(self.grid.labels, cache.bcount)
        return {"C_s": int(cs), "uncovered_voxels": int(unc)}

    def state_nbytes(self) -> int:
        """Bytes held by the engine's arrays (tree, best tree, caches, grid, tables)."""
        arrays = [*self.tree, *self.best, *self.cache, *self.grid, *self.phys.tables]
        arrays += [self.dirty, self.knn, self.fs, self.xs, self.counts, self.rng]
        return int(sum(a.nbytes for a in arrays))

    def best_arrays(self) -> TreeArrays:
        self._sync_best()
        return self.best.copy()

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        self._sync_best()
        d = {
            "format": np.int64(CHECKPOINT_FORMAT),
            "seed": np.int64(self.seed),
            "n_end": np.int64(self.n_end),
            "root_mm": self.root_mm,
            "inlet_names": np.array([i.name for i in self.inlets]),
            "inlets_mm": np.array([i.xyz_mm for i in self.inlets], np.float64),
            "inlet_flow_ml_per_min": np.array(
                [i.flow_ml_per_min if i.prescribed else np.nan for i in self.inlets]
            ),
            "rng": self.rng,
            "fs": self.fs,
            "fs_names": np.array(K.FS_NAMES),
            "xs": self.xs,
            "xs_names": np.array(K.XS_NAMES),
            "counts": self.counts,
            "count_names": np.array(K.COUNT_NAMES),
            "kind_names": np.array(REGISTRY_MOVE_NAMES),
            "dirty": self.dirty,
            "tissue_shape": np.asarray(self.tissue.shape, np.int64),
            "tissue_affine": self.tissue.affine,
            "tissue_digest": np.frombuffer(_digest(self.tissue.labels), np.uint8),
        }
        for name, arr in zip(TreeArrays._fields, self.tree):
            d["tree_" + name] = arr
        for name, arr in zip(TreeArrays._fields, self.best):
            d["best_" + name] = arr
        for name, arr in zip(CacheArrays._fields, self.cache):
            if name != "bcount":  # recomputed exactly (integers) on load
                d["cache_" + name] = arr
        if self.knn is not _NO_KNN:
            d["knn"] = self.knn  # rebuilt only at fixed steps: the table in use is state
        return d

    def _restore(self, d: dict):
        self.tree = TreeArrays(*(np.ascontiguousarray(d["tree_" + f]) for f in TreeArrays._fields))
        self.best = TreeArrays(*(np.ascontiguousarray(d["best_" + f]) for f in TreeArrays._fields))
        self.rng = np.ascontiguousarray(d["rng"]).astype(np.uint64)
        self.fs = _by_name(d["fs"], d["fs_names"], K.FS_NAMES, np.float64, "fs", K.FS_DEFAULTS)
        self.xs = _by_name(d["xs"], d["xs_names"], K.XS_NAMES, np.int64, "xs")
        self.counts = np.zeros((len(K.COUNT_NAMES), N_KINDS), np.int64)
        names = [str(x) for x in d["kind_names"]]
        unknown = sorted(set(names) - set(REGISTRY_MOVE_NAMES))
        if unknown:
            raise CheckpointError(
                f"checkpoint counts move kinds this version does not know ({', '.join(unknown)})"
                ": it was written by another version of SAVO Studio; resume it with that one"
            )
        for j, name in enumerate(names):  # kinds added since are 0, as never drawn
            self.counts[:, REGISTRY_MOVE_NAMES.index(name)] = d["counts"][:, j]
        self.dirty = np.ascontiguousarray(d["dirty"]).astype(np.int32)
        n = self.tree.parent.size
        self.cache = new_cache(n, self.tissue.shape)
        self.cache.seg_len[:] = d["cache_seg_len"]
        self.cache.seg_d6[:] = d["cache_seg_d6"]
        self.cache.term_r[:] = d["cache_term_r"]
        # sphere counts are integers: rebuild them exactly from the terminal spheres
        for v in range(self.n_end, n):
            x, y, z = self.tree.pos[v]
            K.sphere_add(self.grid, self.cache.bcount, x, y, z, self.cache.term_r[v], 1)
        if self.params.w_swap_local > 0:
            if "knn" not in d:
                raise CheckpointError(
                    "checkpoint has no neighbour table but the parameters use local swaps "
                    "(w_swap_local > 0): it was written with other parameters"
                )
            self.knn = np.ascontiguousarray(d["knn"]).astype(np.int32)
        else:
            self.knn = _NO_KNN
        self.probe = None
        self.init_seconds = 0.0

    def save_checkpoint(self, path) -> Path:
        """Write the whole state atomically (temp file + rename); keep the previous one."""
        path = Path(path)
        buf = io.BytesIO()
        d = self.state_dict()
        np.savez(buf, **d)
        payload = buf.getvalue()
        digest = hashlib.sha256(payload).hexdigest().encode()
        blob = b"SAVOCKPT1\n" + digest + b"\n" + payload
        return atomic_write(
            path, blob, keep_previous=path.with_name(path.stem + ".prev" + path.suffix)
        )

    @staticmethod
    def read_checkpoint(path) -> dict:
        path = Path(path)
        try:
            blob = path.read_bytes()
        except OSError as e:
            raise CheckpointError(f"{path}: cannot read checkpoint ({e.strerror})") from e
        head, _, rest = blob.partition(b"\n")
        digest, _, payload = rest.partition(b"\n")
        if head != b"SAVOCKPT1":
            raise CheckpointError(f"{path}: not a SAVO checkpoint (bad header)")
        if hashlib.sha256(payload).hexdigest().encode() != digest:
            raise CheckpointError(
                f"{path}: checkpoint is corrupt (checksum mismatch; truncated or altered); "
                "it was not used: resume from the previous checkpoint "
                f"({path.stem}.prev{path.suffix}) or start again"
            )
        try:
            with np.load(io.BytesIO(payload)) as z:
                return {k: z[k] for k in z.files}
        except Exception as e:
            raise CheckpointError(f"{path}: checkpoint cannot be decoded ({e})") from e

    @classmethod
    def from_checkpoint(cls, path, tissue: Tissue, params: Params) -> Annealer:
        d = cls.read_checkpoint(path)
        if int(d["format"]) == 1:
            d = _migrate_format1(d, path)
        if int(d["format"]) != CHECKPOINT_FORMAT:
            raise CheckpointError(
                f"{path}: checkpoint format {int(d['format'])} is not supported (this version "
                f"reads formats 1 and {CHECKPOINT_FORMAT}): resume it with the version that "
                "wrote it, or delete the checkpoints to start the run again"
            )
        if (
            tuple(d["tissue_shape"]) != tissue.shape
            or not np.array_equal(d["tissue_affine"], tissue.affine)
            or bytes(d["tissue_digest"]) != _digest(tissue.labels)
        ):
            raise CheckpointError(f"{path}: checkpoint belongs to a different tissue")
        if int(d["n_end"]) != params.n_end:
            raise CheckpointError(
                f"{path}: checkpoint has n_end {int(d['n_end'])}, parameters say {params.n_end}"
            )
        return cls(tissue, None, params, int(d["seed"]), inlets=_checkpoint_inlets(d), _state=d)

    # ------------------------------------------------------------------ checks
    def check_invariants(self, t: TreeArrays | None = None) -> None:
        """Raise AssertionError unless the tree is a valid SAVO tree (binary, connected,
        terminal counts and flows consistent)."""
        t = t or self.tree
        check_tree_invariants(t.parent, t.child, t.nterm, self.n_end, self.n_inlets)


def check_tree_invariants(parent, child, nterm, n_end, n_inlets: int = 1) -> None:
    """Assert that the arrays are a valid SAVO forest of ``n_inlets`` trees (one: the paper's
    tree): binary, connected, terminal counts and flows consistent."""
    n = len(parent)
    k = n_inlets
    assert n == 2 * n_end, "node count must be 2 N_end"
    for i in range(k):
        assert parent[i] == -1 and child[i, 1] == -1 and child[i, 0] >= k, "inlet has one child"
    for v in range(k, n):
        p = parent[v]
        assert 0 <= p < n, f"node {v} has no valid parent"
        assert child[p, 0] == v or child[p, 1] == v, f"parent of {v} does not list it"
    bif = np.arange(k, n_end)
    term = np.arange(n_end, n)
    assert np.all(child[bif] >= 0), "every bifurcation has two children"
    assert np.all(child[term] == -1), "terminals have no children"
    cnt = np.zeros(n, np.int64)
    for v in term:  # walk up; also proves acyclicity (bounded walk)
        x = v
        steps = 0
        while x >= 0:
            cnt[x] += 1
            x = parent[x]
            steps += 1
            assert steps <= n, "cycle in the tree"
    assert np.array_equal(cnt, nterm), "terminal counts (flows) inconsistent"
    ch = child[bif]
    assert np.array_equal(nterm[bif], nterm[ch[:, 0]] + nterm[ch[:, 1]]), "flow conservation"
    assert int(nterm[:k].sum()) == n_end, "every terminal hangs from one inlet"


def _checkpoint_inlets(d: dict) -> tuple[Inlet, ...]:
    """The inlets a checkpoint was written with (one named "root" before inlets had names)."""
    if "inlet_names" not in d:
        return (Inlet(ROOT_NAME, np.asarray(d["root_mm"], dtype=np.float64)),)
    out = []
    for name, xyz, flow in zip(d["inlet_names"], d["inlets_mm"], d["inlet_flow_ml_per_min"]):
        f = float(flow)
        out.append(Inlet(str(name), xyz, "free" if np.isnan(f) else "prescribed",
                         None if np.isnan(f) else f))  # fmt: skip
    return tuple(out)


def _by_name(values, names, want: tuple[str, ...], dtype, what: str, defaults=None):
    """A state array in this version's slot order, from a checkpoint's values and names;
    a slot named in ``defaults`` that an older checkpoint lacks takes its default."""
    got = [str(x) for x in names]
    vals = list(np.asarray(values))
    for name, value in (defaults or {}).items():
        if name in want and name not in got:
            got.append(name)
            vals.append(value)
    if sorted(got) != sorted(want):
        raise CheckpointError(
            f"checkpoint's {what} holds {', '.join(got)}; this version needs "
            f"{', '.join(want)}: it was written by another version of SAVO Studio"
        )
    return np.ascontiguousarray([vals[got.index(n)] for n in want], dtype=dtype)


def _migrate_format1(d: dict, path) -> dict:
    """A format-1 checkpoint (numbered slots) as format 2 (named); the state is unchanged,
    so the resumed run is still bit-identical to an uninterrupted one."""
    d = dict(d)
    xs = np.asarray(d["xs"], np.int64)
    if xs.size not in (17, 23) or np.asarray(d["fs"]).size != 8:
        raise CheckpointError(
            f"{path}: format-1 checkpoint with {xs.size} integer slots (expected 17 or 23): "
            "it cannot be read; delete the checkpoints to start the run again"
        )
    names = [*_FORMAT1_XS, "n_dirty"]
    d["xs"] = np.array([*xs[:6], xs[_FORMAT1_N_DIRTY]], np.int64)
    d["xs_names"] = np.array(names)
    d["fs_names"] = np.array(["T", "alpha", "C_w", "C_v", "C_o", "best_C_w", "best_C_v",
                              "best_C_o"])  # fmt: skip
    n_opt = (xs.size - 17) // 2
    kinds = [*PAPER_MOVE_NAMES, *REGISTRY_MOVE_NAMES[len(PAPER_MOVE_NAMES) :][:n_opt]]
    prop = [*xs[6:11], *xs[17 : 17 + n_opt]]
    acc = [*xs[11:16], *xs[17 + n_opt : 17 + 2 * n_opt]]
    d["counts"] = np.array([prop, acc], np.int64)
    d["count_names"] = np.array(["proposed", "accepted"])
    d["kind_names"] = np.array(kinds)
    d["format"] = np.int64(CHECKPOINT_FORMAT)
    return d


#: the neighbour table passed to the loop when local swaps are off
_NO_KNN = np.zeros((1, 1), np.int32)


def _digest(labels: np.ndarray) -> bytes:
    return hashlib.sha256(np.ascontiguousarray(labels).tobytes()).digest()
