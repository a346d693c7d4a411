"""The initial topology: the exact draw equals the limit of the paper's swap randomisation."""

from __future__ import annotations

import collections

import numpy as np
import pytest
from scipy.stats import chi2_contingency

from savo_gui.core import kernels as K
from savo_gui.core.annealer import Annealer, check_tree_invariants
from savo_gui.core.params import Params
from savo_gui.core.rng import new_state
from savo_gui.core.state import maximally_asymmetric_tree
from savo_gui.core.topology import stationary_topology

N_END = 4  # 30 distinct labelled topologies: small enough to count each


def _sampler_counts(n, seed, max_tries=10_000):
    rng = new_state(seed)
    c = collections.Counter()
    for _ in range(n):
        t = stationary_topology(N_END, rng, max_tries=max_tries)
        c[tuple(t.parent[1:])] += 1
    return c


def _chain_counts(n, seed, thin=30):
    tree = maximally_asymmetric_tree(N_END)
    rng = new_state(seed)
    c = collections.Counter()
    K.random_swaps(tree, rng, 1000)
    for _ in range(n):
        K.random_swaps(tree, rng, thin)
        c[tuple(tree.parent[1:])] += 1
    return c


def _p_same(a, b):
    keys = sorted(set(a) | set(b))
    return chi2_contingency(np.array([[a[k] for k in keys], [b[k] for k in keys]]))[1]


@pytest.fixture(scope="module")
def chain():
    return _chain_counts(40_000, seed=2)


def test_exact_draw_has_the_distribution_of_the_papers_swap_chain(chain):
    draws = _sampler_counts(40_000, seed=1)
    assert len(draws) == len(chain) == 30
    assert _p_same(draws, chain) > 1e-3


def test_the_comparison_can_tell_a_uniform_draw_from_the_chain(chain):
    # without the rejection step the draw is uniform over topologies, which the chain is not
    uniform = _sampler_counts(40_000, seed=1, max_tries=1)
    assert _p_same(uniform, chain) < 1e-6


@pytest.mark.parametrize("n_end", [2, 3, 17, 4096, 16_384])
def test_exact_draw_is_a_valid_tree_with_the_first_bifurcation_on_top(n_end):
    t = stationary_topology(n_end, new_state(n_end))
    check_tree_invariants(t.parent, t.child, t.nterm, n_end)
    assert t.child[0, 0] == 1 and t.parent[1] == 0


def test_literal_swaps_remain_available(small_tissue):
    p = Params(n_end=16, steps=10, init_topology="swaps", init_swaps_per_node=10)
    ann = Annealer(small_tissue, (-10, -6, -4), p, seed=0)
    check_tree_invariants(ann.tree.parent, ann.tree.child, ann.tree.nterm, 16)
    with pytest.raises(ValueError, match="init_topology must be one of"):
        Params(init_topology="shuffled")
