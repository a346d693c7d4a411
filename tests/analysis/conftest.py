"""Hand-built trees whose segments, orders, ratios and lengths are known by hand, and the
location of the shared BraVa data (``<repo>/../shared/data``)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from savo_gui.model.tree import VascularTree

REPO = Path(__file__).resolve().parents[2]
SHARED_DATA = (REPO / ".." / "shared" / "data").resolve()


def shared_path(*parts) -> Path:
    p = SHARED_DATA.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"shared data not found at {p} (expected ../shared/data beside the repo)")
    return p


@pytest.fixture(scope="session")
def brava_cng() -> Path:
    return shared_path("brava", "CNG")


@pytest.fixture(scope="session")
def brava_root() -> Path:
    return shared_path("brava")


@pytest.fixture(scope="session")
def peer_run() -> Path:
    return shared_path("peers", "svv_mni_left_2mm_4000")


@pytest.fixture(scope="session")
def povray_exe() -> str:
    exe = shutil.which("povray")
    if exe is None:
        pytest.skip("POV-Ray is not installed (Debian package povray)")
    return exe


@pytest.fixture
def y_tree() -> VascularTree:
    r"""T1, in the plane z = 0 (mm)::

        node  xyz          parent  radius   (radius of the compartment parent -> node)
        0     (0, 0)       -1      2.0      root
        1     (0, 3)        0      2.4      \
        2     (0, 7)        1      1.8       } root chain: S0, length 3+4+5 = 12,
        3     (0, 12)       2      1.8      /  radius mean 2.0, median 1.8
        4     (3, 16)       3      1.5      S_A: length 5, radius 1.5 (a branch point)
        5     (-6, 20)      3      1.0      \  S_B: length 10 + 3 = 13, radius 1.0
        6     (-6, 23)      5      1.0      /  (a chain ending at a terminal)
        7     (3, 20)       4      1.0      S_C: length 4, terminal
        8     (7, 19)       4      1.0      S_D: length 5, terminal

    Segments in topological order: S0, S_A, S_B, S_C, S_D. Strahler: C = D = B = 1, A = 2,
    S0 = 2. Branch points: node 3 (parent S0 r 2, daughters 1.5 and 1.0: r_p/r_d> = 4/3,
    r_p/r_d< = 2) and node 4 (parent 1.5, daughters 1, 1: both ratios 1.5; gamma =
    ln 2 / ln 1.5).
    """
    xyz = np.array(
        [[0, 0], [0, 3], [0, 7], [0, 12], [3, 16], [-6, 20], [-6, 23], [3, 20], [7, 19]],
        dtype=float,
    )
    xyz = np.c_[xyz, np.zeros(len(xyz))]
    parent = np.array([-1, 0, 1, 2, 3, 3, 5, 4, 4])
    radius = np.array([2.0, 2.4, 1.8, 1.8, 1.5, 1.0, 1.0, 1.0, 1.0])
    return VascularTree(xyz, parent, radius, name="T1")


@pytest.fixture
def demotion_tree() -> VascularTree:
    """T2, one compartment per segment (nodes on a line; lengths irrelevant)::

        S0 (r 4) -> P (r 3) and Q (r 1.0)
        P -> R (r 2) and U (r 2);  R -> a, b (r 1);  U -> c, d (r 1);  Q -> e, f (r 0.9)

    Strahler: a..f = 1, R = U = Q = 2, P = 3, S0 = 3. Q is as thin as a terminal, so MDDSO
    demotes it to 1 (worked out in test_orders.py); everything else keeps its Strahler order.
    Node order: 0 root, 1 S0, 2 P, 3 Q, 4 R, 5 U, 6 a, 7 b, 8 c, 9 d, 10 e, 11 f.
    """
    parent = np.array([-1, 0, 1, 1, 2, 2, 4, 4, 5, 5, 3, 3])
    radius = np.array([4.0, 4.0, 3.0, 1.0, 2.0, 2.0, 1.0, 1.0, 1.0, 1.0, 0.9, 0.9])
    xyz = np.c_[np.arange(12.0), np.zeros(12), np.zeros(12)]
    return VascularTree(xyz, parent, radius, name="T2")


@pytest.fixture
def cycle_tree() -> VascularTree:
    """T3, a tree on which MDDSO cycles with period 2 (worked out in test_orders.py).

    One compartment per segment; segment k ends at node k+1::

        node  parent  radius        node  parent  radius
        1     0       0.93 (root)   6     3       0.31 (terminal)
        2     1       0.31          7     3       0.62 (terminal)
        3     1       0.93          8     4       1.24 (terminal)
        4     2       1.55          9     4       0.31 (terminal)
        5     2       1.55 (terminal)
    """
    parent = np.array([-1, 0, 1, 1, 2, 2, 3, 3, 4, 4])
    radius = np.array([0.62, 0.93, 0.31, 0.93, 1.55, 1.55, 0.31, 0.62, 1.24, 0.31])
    xyz = np.c_[np.arange(10.0), np.zeros(10), np.zeros(10)]
    return VascularTree(xyz, parent, radius, name="T3")


@pytest.fixture
def flow_tree() -> VascularTree:
    """T4, a generated-style tree with flows (ml/min) and radii from f = eps r^3.2::

        inlet 0 -> 1 (flow 100) -> A = node 2 (60) and B = node 3 (40)
        A -> A1 = node 4 (35) and A2 = node 5 (25);  B -> B1 = 6 (20), B2 = 7 (20)
        A1 -> 8 (20), 9 (15)

    Terminals: 5, 6, 7, 8, 9. Every bifurcation conserves flow, so gamma = 3.2 everywhere.
    """
    parent = np.array([-1, 0, 1, 1, 2, 2, 3, 3, 4, 4])
    flow = np.array([100.0, 100, 60, 40, 35, 25, 20, 20, 20, 15])
    radius = 1.5 * (flow / 100.0) ** (1 / 3.2)
    xyz = np.array(
        [
            [0, 0, 0],
            [0, 0, 10],
            [10, 0, 20],
            [-10, 0, 20],
            [15, 0, 30],
            [10, 5, 28],
            [-15, 0, 30],
            [-10, -5, 30],
            [20, 0, 35],
            [15, 5, 37],
        ],
        dtype=float,
    )
    return VascularTree(xyz, parent, radius, flow, name="T4")


def _random_tree(rng: np.random.Generator, n_bif: int = 30, chain_p: float = 0.3) -> VascularTree:
    """A random tree with bifurcations, occasional trifurcations and unbranched chains."""
    par = [-1, 0]
    leaves = [1]
    while len(par) < 4 * n_bif:
        leaf = leaves.pop(int(rng.integers(len(leaves))))
        u = rng.random()
        kids = 1 if u < chain_p else (3 if u > 0.93 else 2)
        for _ in range(kids):
            par.append(leaf)
            leaves.append(len(par) - 1)
    n = len(par)
    xyz = rng.normal(size=(n, 3)) * 5
    r = rng.choice([0.31, 0.62, 0.93, 1.24, 1.55], size=n)
    perm = np.concatenate(([0], rng.permutation(np.arange(1, n))))  # scramble the order
    inv = np.argsort(perm)
    p = np.array(par)
    new_par = np.where(p[perm] < 0, -1, inv[np.maximum(p[perm], 0)])
    return VascularTree(xyz[perm], new_par, r[perm], ids=perm * 10 + 7, name="random")


@pytest.fixture
def make_random_tree():
    """Builder of random trees (bifurcations, trifurcations, chains, scrambled order)."""
    return _random_tree
