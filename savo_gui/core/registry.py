"""The move kinds of the engine, in one table.

Everything that depends on the set of moves is derived from :data:`MOVES`: the kind numbers the
kernels use, the cumulative weights the Metropolis loop draws a kind from
(:func:`savo_gui.core.state.make_physics`), which kinds the schedule probes evaluate
(:func:`savo_gui.core.loop.probe_deltas`), the proposal and acceptance counters in the engine
state and its checkpoints, the ``acc_<name>`` columns of ``progress.csv``, and the acceptance
plot of the desktop application.

A kind is a *target* (which nodes it moves: a bifurcation, a terminal, or a pair of nodes
whose parents it swaps) and a *proposal* (how the new position or pair is drawn; the proposal
kernels are in :mod:`savo_gui.core.proposals`). A new kind of an existing proposal is one row
here; a new proposal is a row here and its kernel there (docs/architecture.md, "Adding a move").

The paper's five kinds come first, in the order of its Table of move weights; with the options'
weights at 0 the loop draws exactly the random numbers it always drew.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "MoveKind",
    "MOVES",
    "MOVE_NAMES",
    "PAPER_MOVE_NAMES",
    "N_KINDS",
    "N_PAPER_KINDS",
    "kind_index",
    "BIFURCATION",
    "TERMINAL",
    "PAIR",
    "PROPOSALS",
]

#: targets
BIFURCATION, TERMINAL, PAIR = 0, 1, 2
#: proposal kernels (savo_gui.core.proposals), by the name a row gives
PROPOSALS = ("cube", "fermat", "aim", "random_pair", "near_pair")

#: cost terms a move of each target can change (a terminal move changes the supply term too)
_TERMS = {
    BIFURCATION: ("C_w", "C_v", "C_o"),
    TERMINAL: ("C_w", "C_v", "C_o", "C_s"),
    PAIR: ("C_w", "C_v", "C_o"),
}


@dataclass(frozen=True)
class MoveKind:
    """One row of the move table.

    Attributes
    ----------
    name : str
        Short name: ``ChunkReport`` keys, the ``acc_<name>`` column of progress.csv.
    weight : str
        The :class:`~savo_gui.core.params.Params` field holding its weight.
    target : int
        :data:`BIFURCATION`, :data:`TERMINAL` or :data:`PAIR`.
    proposal : str
        One of :data:`PROPOSALS`.
    step : str or None
        For the ``cube`` proposal, the Params field holding the maximum displacement (m).
    label : str
        What the desktop application calls it.
    paper : bool
        One of the paper's moves (always reported).
    """

    name: str
    weight: str
    target: int
    proposal: str
    label: str
    paper: bool = False
    step: str | None = None

    @property
    def terms(self) -> tuple[str, ...]:
        """The cost terms this kind can change."""
        return _TERMS[self.target]

    @property
    def changes_supply(self) -> bool:
        return "C_s" in self.terms


MOVES: tuple[MoveKind, ...] = (
    # the paper's Table of move weights
    MoveKind("bif_small", "w_bif_small", BIFURCATION, "cube", "bifurcation, small step", True,
             "d_small_m"),
    MoveKind("bif_large", "w_bif_large", BIFURCATION, "cube", "bifurcation, large step", True,
             "d_large_m"),
    MoveKind("term_small", "w_term_small", TERMINAL, "cube", "terminal, small step", True,
             "d_small_m"),
    MoveKind("term_large", "w_term_large", TERMINAL, "cube", "terminal, large step", True,
             "d_large_m"),
    MoveKind("swap", "w_swap", PAIR, "random_pair", "swap", True),
    # options beyond the paper (weight 0 in the paper preset; docs/quality.md)
    MoveKind("swap_local", "w_swap_local", PAIR, "near_pair", "swap with a near node"),
    MoveKind("bif_opt", "w_bif_opt", BIFURCATION, "fermat", "bifurcation to its Fermat point"),
    MoveKind("term_aim", "w_term_aim", TERMINAL, "aim", "terminal aimed at unsupplied tissue"),
)  # fmt: skip

for _m in MOVES:
    assert _m.proposal in PROPOSALS, _m
    assert (_m.proposal == "cube") == (_m.step is not None), _m

MOVE_NAMES = tuple(m.name for m in MOVES)
PAPER_MOVE_NAMES = tuple(m.name for m in MOVES if m.paper)
N_KINDS = len(MOVES)
N_PAPER_KINDS = len(PAPER_MOVE_NAMES)
assert MOVE_NAMES[:N_PAPER_KINDS] == PAPER_MOVE_NAMES, "the paper's kinds come first"


def kind_index(name: str) -> int:
    """The kernels' number of a move kind."""
    return MOVE_NAMES.index(name)
