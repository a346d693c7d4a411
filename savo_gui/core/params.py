"""The one parameter model of SAVO, with the paper's defaults and units in the names.

Every engine parameter lives in :class:`Params`. The GUI form, the command-line flags and
TOML files all fill the same object, and every run saves it (``params.toml``).

Defaults are the paper's "Table of parameters" and "Table of move weights" (Keelan, Chung &
Hague, *Development of a globally optimised model of the cerebral arteries*). Choices the paper
leaves open are parameters too; ``docs/choices.md`` gives the reason for each default.
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
from dataclasses import dataclass, field, fields
from decimal import Decimal, InvalidOperation, localcontext
from pathlib import Path

import tomllib

from .registry import MOVES, TERMINAL

__all__ = [
    "Params",
    "ParamError",
    "DISPLAY_KEYS",
    "SECTIONS",
    "display_order",
    "display_value",
    "parse_display",
    "parameter_list",
    "parameter_table",
    "used_when",
    "PRESETS",
    "DEFAULT_PRESET",
    "PRESET_LABELS",
    "STEPS_PER_TERMINAL",
    "FAST_STEPS_PER_TERMINAL",
    "preset",
]


class ParamError(ValueError):
    """A parameter value is invalid; the message names the parameter and the fix."""


def _f(
    default,
    doc,
    unit="",
    lo=None,
    hi=None,
    lo_open=False,
    choices=None,
    *,
    label=None,
    shown=None,
    level="advanced",
    section=None,
    used_if=(),
):
    """A parameter: its default, the paper's meaning (``doc``), its SI ``unit``, the allowed
    range or ``choices``, and how people see it (:data:`DISPLAY_KEYS`):

    label
        its display name in words (the form, ``savo run --list-params``, the docs);
    shown
        ``(unit, scale)``: the unit it is shown in and the factor from SI to it (``("µm",
        1e6)``: 150e-6 m shows as 150 µm); default the SI unit, scale 1;
    level, section
        "basic" or "advanced", and the group it is shown in;
    used_if
        ``((field, values), reason)`` pairs, all of which must hold for the parameter to be
        used (``values``: a tuple of the choices, or ``">0"``); otherwise ``reason`` says why
        it is not (:meth:`Params.unused`).
    """
    display_unit, scale = shown if shown is not None else (unit, 1)
    return field(
        default=default,
        metadata={
            "doc": doc,
            "unit": unit,
            "lo": lo,
            "hi": hi,
            "lo_open": lo_open,
            "choices": choices,
            "label": label,
            "display_unit": display_unit,
            "scale": scale,
            "level": level,
            "section": section,
            "used_if": tuple(used_if),
        },
    )


#: the metadata keys about how a parameter is shown (see :func:`_f`)
DISPLAY_KEYS = ("label", "display_unit", "scale", "level", "section", "used_if")
#: the sections of the form, in order (basic first); a section may hold both levels
SECTIONS = (
    "Tree and run length",
    "Physiology",
    "Temperature schedule",
    "Initial tree",
    "Cost weights",
    "The paper's moves",
    "Moves beyond the paper",
    "Bookkeeping",
)
_PAPER_MOVES, _NEW_MOVES = "The paper's moves", "Moves beyond the paper"
_PAPER_SCHEDULE = (
    (("t_schedule", ("paper",)), "not used by the measured schedule, which sets T from the run"),
)
_MEASURED_SCHEDULE = ((("t_schedule", ("measured",)), "used by the measured schedule only"),)
_RANDOM_TREE = ((("init_tree", ("random",)), "not used by the constructive initial tree"),)
_CONSTRUCTIVE_TREE = (
    (("init_tree", ("constructive",)), "used by the constructive initial tree only"),
)
_LOCAL_SWAPS = ((("w_swap_local", ">0"), "used only when local swaps have a weight"),)


@dataclass
class Params:
    """SAVO parameters, SI units inside (names carry the unit).

    Attributes are grouped as the paper's tables; see ``Params.describe(name)`` for each one's
    meaning and source.
    """

    # --- physiology (Table of parameters) ---
    gamma: float = _f(
        3.2,
        "Bifurcation (branching) exponent: f = eps r^gamma (paper: 3.2, MRI)",
        lo=1.0,
        hi=6.0,
        label="Bifurcation exponent",
        level="basic",
        section="Physiology",
    )
    r_root_m: float = _f(
        1.5e-3,
        "Root radius r_root (paper: 1.5 mm)",
        "m",
        lo=0.0,
        lo_open=True,
        hi=0.05,
        label="Root radius",
        shown=("mm", 1e3),
        level="basic",
        section="Physiology",
    )
    mu_pa_s: float = _f(
        3.6e-3,
        "Blood viscosity mu in Poiseuille's law (paper: 3.6e-3 Pa·s)",
        "Pa·s",
        lo=0.0,
        lo_open=True,
        hi=1.0,
        label="Blood viscosity",
        shown=("mPa·s", 1e3),
        level="basic",
        section="Physiology",
    )
    m_b_w_per_m3: float = _f(
        648.0,
        "Metabolic cost of blood volume m_b (paper: 648 J/s/m³)",
        "W/m³",
        lo=0.0,
        hi=1e7,
        label="Metabolic cost of blood",
        level="basic",
        section="Physiology",
    )
    q_grey_per_s: float = _f(
        10.9e-3,
        "Flow requirement of grey matter q_req,grey (paper: 10.9e-3 (m³/s)/m³, SPECT)",
        "s⁻¹",
        lo=0.0,
        lo_open=True,
        hi=10.0,
        label="Grey-matter perfusion",
        shown=("ml/100 ml/min", 6000),
        level="basic",
        section="Physiology",
    )
    q_white_per_s: float = _f(
        3.57e-3,
        "Flow requirement of white matter q_req,white (paper: 3.57e-3 (m³/s)/m³, SPECT)",
        "s⁻¹",
        lo=0.0,
        lo_open=True,
        hi=10.0,
        label="White-matter perfusion",
        shown=("ml/100 ml/min", 6000),
        level="basic",
        section="Physiology",
    )
    r_ex_m: float = _f(
        150e-6,
        "Exclusion radius R_ex: vessels wider than this pay C_o inside tissue (paper: 150 µm)",
        "m",
        lo=0.0,
        hi=0.05,
        label="Exclusion radius",
        shown=("µm", 1e6),
        level="basic",
        section="Physiology",
    )
    n_end: int = _f(
        4096,
        "Number of terminal nodes N_end (paper: 4096)",
        lo=2,
        hi=1 << 22,
        label="Terminals",
        level="basic",
        section="Tree and run length",
    )

    # --- annealing (Table of parameters) ---
    steps: int = _f(
        10**10,
        "SA steps S (paper: 1e10)",
        lo=0,
        label="Annealing steps",
        level="basic",
        section="Tree and run length",
    )
    t_init: float = _f(
        1e12,
        "Initial SA temperature T_init (paper: 1e12)",
        lo=0.0,
        lo_open=True,
        label="Initial temperature",
        level="basic",
        section="Temperature schedule",
        used_if=_PAPER_SCHEDULE,
    )
    t_final: float = _f(
        1e-10,
        "Final SA temperature T_final (paper: 1e-10)",
        lo=0.0,
        lo_open=True,
        label="Final temperature",
        level="basic",
        section="Temperature schedule",
        used_if=_PAPER_SCHEDULE,
    )
    a_wv: float = _f(
        1e4,
        "Weight A_wv of pumping + volume cost (paper: 1e4)",
        lo=0.0,
        label="Weight of pumping and volume cost",
        section="Cost weights",
    )
    a_o: float = _f(
        1e15,
        "Weight A_o of the exclusion penalty C_o (paper: 1e15)",
        lo=0.0,
        label="Weight of the exclusion penalty",
        section="Cost weights",
    )
    a_s: float = _f(
        1e30,
        "Weight A_s of the supply penalty C_s (paper: 1e30)",
        lo=0.0,
        label="Weight of the supply penalty",
        section="Cost weights",
    )

    # --- moves (Table of move weights; the weights' display names come from the registry) ---
    d_small_m: float = _f(
        1e-3,
        "Small maximum displacement d_move (paper: 1 mm)",
        "m",
        lo=0.0,
        lo_open=True,
        hi=1.0,
        label="Small step",
        shown=("mm", 1e3),
        section=_PAPER_MOVES,
    )
    d_large_m: float = _f(
        1e-2,
        "Large maximum displacement d_move (paper: 1 cm)",
        "m",
        lo=0.0,
        lo_open=True,
        hi=1.0,
        label="Large step",
        shown=("mm", 1e3),
        section=_PAPER_MOVES,
    )
    w_bif_small: float = _f(
        0.675, "Weight: move a bifurcation by up to d_small (paper: 0.675)", lo=0.0
    )
    w_bif_large: float = _f(
        0.075, "Weight: move a bifurcation by up to d_large (paper: 0.075)", lo=0.0
    )
    w_term_small: float = _f(
        0.045, "Weight: move a terminal by up to d_small (paper: 0.045)", lo=0.0
    )
    w_term_large: float = _f(
        0.005, "Weight: move a terminal by up to d_large (paper: 0.005)", lo=0.0
    )
    w_swap: float = _f(0.2, "Weight: swap the parents of two nodes (paper: 0.2)", lo=0.0)

    # --- moves beyond the paper (options, weight 0 = off; docs/quality.md gives the reasons) ---
    w_swap_local: float = _f(
        0.0,
        "Weight: swap the parents of a node and of one of its knn_k nearest nodes (not in the "
        "paper; a swap of two random nodes of a large tree is almost always rejected)",
        lo=0.0,
    )
    w_bif_opt: float = _f(
        0.0,
        "Weight: move a bifurcation a random fraction of the way to the point minimising its "
        "three segments' pumping + volume cost, the weighted Fermat point (not in the paper)",
        lo=0.0,
    )
    w_term_aim: float = _f(
        0.0,
        "Weight: move a terminal next to an unsupplied tissue voxel within aim_reach sphere "
        "radii of it (not in the paper)",
        lo=0.0,
    )
    swap_relax: str = _f(
        "off",
        "'fermat': every swap also moves the bifurcations it rewires to their Fermat points "
        "before Metropolis judges it (undone exactly if rejected); 'off': the paper's swap",
        choices=("off", "fermat"),
        label="Relax swapped bifurcations",
        section=_NEW_MOVES,
    )
    knn_k: int = _f(
        12,
        "Nearest nodes a local swap chooses its second node from",
        lo=1,
        hi=256,
        label="Near nodes for a local swap",
        section=_NEW_MOVES,
        used_if=_LOCAL_SWAPS,
    )
    knn_rebuild_steps_per_node: float = _f(
        250.0,
        "The nearest-node table of local swaps is rebuilt every this many steps per terminal",
        lo=1.0,
        label="Near-node table rebuilt every",
        shown=("steps per terminal", 1),
        section=_NEW_MOVES,
        used_if=_LOCAL_SWAPS,
    )
    aim_reach: float = _f(
        2.0,
        "Aimed terminal moves look for unsupplied voxels within this many sphere radii",
        lo=1.0,
        hi=10.0,
        label="Reach of aimed terminal moves",
        shown=("sphere radii", 1),
        section=_NEW_MOVES,
        used_if=((("w_term_aim", ">0"), "used only when aimed terminal moves have a weight"),),
    )
    terminal_positions: str = _f(
        "free",
        "'free': terminals move (the paper); 'fixed': they never move: every move kind that "
        "moves a terminal gets weight 0 (measured terminal positions; a fair comparison with "
        "another tree's terminals). Swaps and the other moves still change the topology and "
        "the bifurcations",
        choices=("free", "fixed"),
        label="Terminal positions",
        section=_NEW_MOVES,
    )

    exclusion_ceiling: str = _f(
        "off",
        "'off': the paper; 'initial': no move is accepted that would raise the exclusion "
        "cost C_o above the initial tree's. With fixed terminals and A_o = 0 the run then "
        "minimises pumping among trees no worse than their start on every term (a strict "
        "improvement on another tool's tree: docs/quality.md)",
        choices=("off", "initial"),
        label="Exclusion no worse than the start",
        section=_NEW_MOVES,
    )

    # --- temperature schedule beyond the paper ---
    t_schedule: str = _f(
        "paper",
        "'paper': T falls geometrically from t_init to t_final; 'measured': T_init is set from "
        "the run's own pumping-move cost changes (t_init_accept) and T falls geometrically to "
        "t_final_ratio x T_init (t_init, t_final unused)",
        choices=("paper", "measured"),
        label="Temperature schedule",
        level="basic",
        section="Temperature schedule",
    )
    t_init_accept: float = _f(
        0.5,
        "Measured schedule: T_init makes the median uphill pumping move of the initial tree "
        "accepted with this probability (T_init = -median(dC+) / ln p)",
        lo=0.0,
        lo_open=True,
        hi=0.999,
        label="Initial acceptance of uphill moves",
        shown=("%", 100),
        level="basic",
        section="Temperature schedule",
        used_if=_MEASURED_SCHEDULE,
    )
    t_final_ratio: float = _f(
        1e-6,
        "Measured schedule: T_final / T_init",
        lo=0.0,
        lo_open=True,
        hi=1.0,
        label="Final temperature over initial",
        level="basic",
        section="Temperature schedule",
        used_if=_MEASURED_SCHEDULE,
    )
    t_probe_moves: int = _f(
        4000,
        "Measured schedule: pumping moves proposed (and not kept) to measure the cost changes",
        lo=10,
        hi=10_000_000,
        label="Moves probed for the initial temperature",
        section="Temperature schedule",
        used_if=_MEASURED_SCHEDULE,
    )

    # --- initialisation (Outline of the algorithm) ---
    init_topology: str = _f(
        "stationary",
        "How the initial topology is randomised: 'stationary' draws it exactly from the limit "
        "of the paper's swap randomisation (O(N), docs/choices.md); 'swaps' applies "
        "init_swaps_per_node x N random swaps literally",
        choices=("stationary", "swaps"),
        label="Initial topology",
        section="Initial tree",
        used_if=_RANDOM_TREE,
    )
    init_swaps_per_node: float = _f(
        1000.0,
        "Random swaps per node when init_topology is 'swaps' (paper: 1000 x N)",
        lo=0.0,
        label="Random swaps per node",
        section="Initial tree",
        used_if=(
            *_RANDOM_TREE,
            (("init_topology", ("swaps",)), "used only when the initial topology is 'swaps'"),
        ),
    )
    init_tree: str = _f(
        "random",
        "'random': the paper's initial tree (random topology, random positions); "
        "'constructive': terminals at supply-sphere centres of the tissue, joined one by one "
        "where each adds the least cost (CCO-like), then annealed (init_topology unused)",
        choices=("random", "constructive"),
        label="Initial tree",
        level="basic",
        section="Initial tree",
    )
    cco_candidates: int = _f(
        40,
        "Constructive tree: nearest segments tried for each new terminal",
        lo=1,
        hi=4096,
        label="Segments tried for each new terminal",
        section="Initial tree",
        used_if=_CONSTRUCTIVE_TREE,
    )
    init_lloyd_iterations: int = _f(
        12,
        "Constructive tree: Lloyd iterations placing the terminals at supply-sphere centres",
        lo=0,
        hi=1000,
        label="Lloyd iterations placing the terminals",
        section="Initial tree",
        used_if=_CONSTRUCTIVE_TREE,
    )

    # --- engine bookkeeping (not in the paper; do not change results) ---
    checkpoint_every_steps: int = _f(
        10_000_000,
        "Steps between checkpoints; the running cost "
        "sums are resynchronised from a full recomputation at "
        "each",
        lo=1,
        label="Checkpoint every",
        shown=("steps", 1),
        section="Bookkeeping",
    )

    # ------------------------------------------------------------------
    def __post_init__(self):
        self.validate()

    @classmethod
    def names(cls) -> list[str]:
        return [f.name for f in fields(cls)]

    @classmethod
    def describe(cls, name: str) -> dict:
        for f in fields(cls):
            if f.name == name:
                return dict(f.metadata, default=f.default, type=f.type)
        raise KeyError(name)

    def unused(self) -> dict[str, str]:
        """The parameters these settings do not use, each with the reason (the metadata's
        ``used_if``): the measured schedule ignores t_init and t_final, the constructive
        initial tree the topology's, and so on. The form greys them; an invalid value typed
        there never blocks a run."""
        out: dict[str, str] = {}
        for f in fields(self):
            for (other, values), reason in f.metadata.get("used_if", ()):
                v = getattr(self, other)
                if values == ">0":
                    ok = isinstance(v, int | float) and not isinstance(v, bool) and v > 0
                else:
                    ok = v in values
                if not ok:
                    out[f.name] = reason
                    break
        return out

    def problems(self) -> dict[str, str]:
        """Every invalid field with the reason (empty when valid)."""
        out: dict[str, str] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            md = f.metadata
            if md.get("choices"):
                if v not in md["choices"]:
                    out[f.name] = f"must be one of {', '.join(map(str, md['choices']))}, got {v!r}"
                continue
            want_int = f.type in (int, "int")
            if isinstance(v, bool) or not isinstance(v, int | float):
                out[f.name] = f"must be a number, got {v!r}"
                continue
            if want_int and float(v) != int(v):
                out[f.name] = f"must be a whole number, got {v!r}"
                continue
            if not math.isfinite(v):
                out[f.name] = f"must be finite, got {v!r}"
                continue
            lo, hi = md.get("lo"), md.get("hi")
            unit = f" {md['unit']}" if md.get("unit") else ""
            if lo is not None and (v < lo or (md.get("lo_open") and v == lo)):
                rel = "greater than" if md.get("lo_open") else "at least"
                out[f.name] = f"must be {rel} {lo:g}{unit}, got {v:g}"
            elif hi is not None and v > hi:
                out[f.name] = f"must be at most {hi:g}{unit}, got {v:g}"
        if not out:
            if self.t_final > self.t_init:
                out["t_final"] = f"must not exceed t_init ({self.t_init:g}), got {self.t_final:g}"
            wsum = sum(self.kind_weights)
            if wsum <= 0:
                out["w_swap"] = "the move weights must not all be zero"
            elif sum(self.moving_kind_weights) <= 0:
                out["terminal_positions"] = (
                    "with fixed terminals some move of bifurcations or a swap needs a weight"
                )
            if self.a_wv == 0 and self.a_o == 0 and self.a_s == 0:
                out["a_wv"] = "the cost weights must not all be zero"
        return out

    def validate(self) -> Params:
        probs = self.problems()
        if probs:
            lines = "; ".join(f"{k} {v}" for k, v in probs.items())
            raise ParamError(f"invalid parameters: {lines}")
        for f in fields(self):
            if f.type in (int, "int"):
                setattr(self, f.name, int(getattr(self, f.name)))
        return self

    # --- derived quantities ---
    @property
    def move_weights(self) -> tuple[float, float, float, float, float]:
        return (
            self.w_bif_small,
            self.w_bif_large,
            self.w_term_small,
            self.w_term_large,
            self.w_swap,
        )

    @property
    def kind_weights(self) -> tuple[float, ...]:
        """Weights of every move kind as the kernels number them (the rows of
        :data:`savo_gui.core.registry.MOVES`: the paper's five, then the options')."""
        return tuple(float(getattr(self, m.weight)) for m in MOVES)

    @property
    def moving_kind_weights(self) -> tuple[float, ...]:
        """:attr:`kind_weights` as the loop draws them: with ``terminal_positions = "fixed"``
        the kinds that move a terminal (registry target TERMINAL) weigh 0."""
        if self.terminal_positions != "fixed":
            return self.kind_weights
        return tuple(0.0 if m.target == TERMINAL else w for w, m in zip(self.kind_weights, MOVES))

    @property
    def alpha(self) -> float:
        """Cooling factor: alpha = exp((ln T_init - ln T_final) / S), T_{n+1} = T_n / alpha.

        The paper writes T_{n+1} = alpha T_n with alpha = exp((ln T_init - ln T_final)/S),
        which would heat; we apply the evident intent, T falling from T_init to T_final in S
        steps, i.e. T_{n+1} = T_n * exp(-(ln T_init - ln T_final)/S). See docs/choices.md.
        """
        if self.steps <= 0:
            return 1.0
        return math.exp(-(math.log(self.t_init) - math.log(self.t_final)) / self.steps)

    # --- (de)serialisation ---
    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict, base: Params | None = None) -> Params:
        known = set(cls.names())
        unknown = sorted(set(d) - known)
        if unknown:
            raise ParamError(
                f"unknown parameter(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}"
            )
        vals = (base or cls()).to_dict()
        vals.update(d)
        p = cls.__new__(cls)
        for k, v in vals.items():
            setattr(p, k, v)
        p.validate()
        return p

    def replace(self, **kw) -> Params:
        return Params.from_dict(kw, base=self)

    @classmethod
    def from_toml(cls, path: str | Path, base: Params | None = None) -> Params:
        path = Path(path)
        try:
            with open(path, "rb") as fh:
                doc = tomllib.load(fh)
        except FileNotFoundError as e:
            raise ParamError(f"{path}: no such parameter file") from e
        except tomllib.TOMLDecodeError as e:
            raise ParamError(f"{path}: not valid TOML ({e})") from e
        table = doc.get("params", doc)
        table = {k: v for k, v in table.items() if not isinstance(v, dict)}
        try:
            return cls.from_dict(table, base=base)
        except ParamError as e:
            raise ParamError(f"{path}: {e}") from e

    def to_toml_table(self) -> dict:
        return self.to_dict()


def _complete_display_metadata() -> None:
    """Fill in what a field's ``_f(...)`` left out: a move weight's display name and section
    come from its row of the move registry (so a new move's weight is shown in words with no
    more than its row: docs/architecture.md, "Adding a move"); any other field without them
    gets a name made from its own and the section "More settings"."""
    by_weight = {m.weight: m for m in MOVES}
    for f in fields(Params):
        md = dict(f.metadata)
        move = by_weight.get(f.name)
        if move is not None:
            md["label"] = md.get("label") or f"Weight: {move.label}"
            md["section"] = md.get("section") or (_PAPER_MOVES if move.paper else _NEW_MOVES)
        md["label"] = md.get("label") or f.name.replace("_", " ").capitalize()
        md["section"] = md.get("section") or "More settings"
        md.setdefault("display_unit", md.get("unit", ""))
        md.setdefault("scale", 1)
        md.setdefault("level", "advanced")
        md.setdefault("used_if", ())
        f.metadata = types.MappingProxyType(md)


_complete_display_metadata()


def display_order() -> list[tuple[str, str, list[str]]]:
    """``(level, section, names)`` in the order the form, the command line's list and the
    docs show them: the basic sections, then the advanced ones, each in :data:`SECTIONS`
    order (sections not listed there last), the names in field order."""
    groups: dict[tuple[str, str], list[str]] = {}
    for f in fields(Params):
        groups.setdefault((f.metadata["level"], f.metadata["section"]), []).append(f.name)
    rank = {s: i for i, s in enumerate(SECTIONS)}
    keys = sorted(groups, key=lambda k: (k[0] != "basic", rank.get(k[1], len(SECTIONS)), k[1]))
    # a setting others depend on (the schedule, the initial tree) leads its section
    deciders = {
        other for f in fields(Params) for (other, _values), _reason in f.metadata["used_if"]
    }
    return [
        (level, section, sorted(groups[(level, section)], key=lambda n: n not in deciders))
        for level, section in keys
    ]


_SI_GROUP = "\u202f"  # narrow no-break space: the SI's digit group separator


def _scale_of(name: str) -> Decimal:
    return Decimal(repr(Params.describe(name)["scale"]))


def _format_decimal(d: Decimal) -> str:
    """Plain for 1e-4 <= |d| < 1e7, else ``1.5e-10``; every digit of ``d`` kept."""
    if d == 0:
        return "0"
    d = d.normalize()
    sign, digits, _exp = d.as_tuple()
    adjusted = d.adjusted()
    if -4 <= adjusted < 7:
        return format(d, "f")
    mantissa = Decimal((sign, digits, -(len(digits) - 1)))
    return f"{format(mantissa, 'f')}e{adjusted}"


def display_value(name: str, value) -> str:
    """``value`` (SI, as the field holds it) as shown to people: in the field's display unit
    (``display_value("r_ex_m", 150e-6) == "150"``, µm). Exact: every digit of the shortest
    repr of the SI value is kept, so :func:`parse_display` gives the same float back."""
    md = Params.describe(name)
    if md.get("choices") or isinstance(value, bool | str):
        return str(value)
    if isinstance(value, int) and md["scale"] == 1:
        return f"{value:,d}".replace(",", _SI_GROUP) if abs(value) >= 100_000 else str(value)
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    with localcontext() as ctx:
        ctx.prec = 60
        return _format_decimal(Decimal(repr(value)) * _scale_of(name))


def parse_display(name: str, text: str):
    """Text typed in the field's display unit -> the SI value (int for whole-number fields:
    "1e6" and "1 000 000" are accepted). Raises ValueError with a reason."""
    md = Params.describe(name)
    if md.get("choices"):
        return str(text).strip()
    s = re.sub(r"[\s_,]", "", str(text))
    if not s:
        raise ValueError("must not be empty")
    try:
        d = Decimal(s)
    except InvalidOperation:
        raise ValueError(f"must be a number, got {text!r}") from None
    if not d.is_finite():
        raise ValueError(f"must be finite, got {text!r}")
    with localcontext() as ctx:
        ctx.prec = 60
        si = d / _scale_of(name)
        if md["type"] in (int, "int"):
            if si != si.to_integral_value():
                raise ValueError(f"must be a whole number, got {text!r}")
            return int(si)
        return float(si)


def _unit_note(md: dict) -> str:
    si, shown = md["unit"], md["display_unit"]
    if shown == si:
        return si
    return f"{si}, shown in {shown}" if si else f"shown in {shown}"


def _si_text(value) -> str:
    if isinstance(value, str) or isinstance(value, int) and not isinstance(value, bool):
        return str(value)
    return _format_decimal(Decimal(repr(value)))


def used_when(name: str) -> str:
    """When ``name`` is used, in the words of its ``used_if``: "t_schedule = paper",
    "w_swap_local > 0"; "always" when it always is."""
    parts = []
    for (other, values), _reason in Params.describe(name)["used_if"]:
        if values == ">0":
            parts.append(f"{other} > 0")
        else:
            parts.append(f"{other} = {' or '.join(map(str, values))}")
    return " and ".join(parts) or "always"


def parameter_list() -> str:
    """Every parameter for ``savo run --list-params``: its name (for ``--set`` and
    params.toml, in SI units), its display name, unit and the paper's default."""
    lines = [
        "Parameters: --set NAME=VALUE takes a NAME below and the value in SI units (the unit "
        "in brackets); the desktop application shows the value in the unit after 'shown in'.",
    ]
    paper = Params()
    for level, section, names in display_order():
        lines.append("")
        lines.append(f"{level.capitalize()}: {section}")
        for name in names:
            md = Params.describe(name)
            unit = f" [{_unit_note(md)}]" if md["unit"] or md["display_unit"] else ""
            default = getattr(paper, name)
            text = _si_text(default)
            if md["display_unit"] != md["unit"]:
                text += f" ({display_value(name, default)} {md['display_unit']})"
            used = used_when(name)
            used = "" if used == "always" else f"; used when {used}"
            lines.append(f"  {name:<28} {md['label']}{unit}; paper: {text}{used}")
    return "\n".join(lines) + "\n"


def parameter_table() -> str:
    """Every parameter as a Markdown table (docs/gui.md), in the form's order, with the
    values as the form shows them."""
    paper, fast = Params(), preset(DEFAULT_PRESET)
    head = (
        "| Setting | Name (`--set`, params.toml) | Unit shown (SI unit) | Paper | SAVO fast "
        "| Used when |\n|---|---|---|---|---|---|\n"
    )
    rows = []
    for level, section, names in display_order():
        rows.append(f"| **{level.capitalize()}: {section}** | | | | | |")
        for name in names:
            md = Params.describe(name)
            shown, si = md["display_unit"], md["unit"]
            unit = shown if shown == si else f"{shown} ({si})" if si else shown
            values = [display_value(name, getattr(p, name)) for p in (paper, fast)]
            rows.append(
                f"| {md['label']} | `{name}` | {unit} | {values[0]} | {values[1]} "
                f"| {used_when(name)} |"
            )
    return head + "\n".join(rows) + "\n"


# Presets offered by the GUI and CLI. "paper" is the paper's method exactly (the defaults of
# Params). "savo-fast" is the winner of the quality benchmark (docs/quality.md) and the preset a
# new run starts from: a constructive initial tree, a temperature schedule measured from the run,
# local swaps and terminal moves aimed at unsupplied voxels, with the paper's five moves kept
# (ergodicity; their weights as the paper's but for the random swap's). Fermat moves and relaxed
# swaps did not win at equal time and stay options.
#: savo-fast's schedule length, per terminal (its steps scale with N_end: :func:`preset`)
FAST_STEPS_PER_TERMINAL = 42_500
_FAST = {
    "init_tree": "constructive",
    "t_schedule": "measured",
    "t_init_accept": 0.7,
    "t_final_ratio": 1e-4,
    "w_swap": 0.02,
    "w_swap_local": 0.15,
    "w_term_aim": 0.02,
}
PRESETS: dict[str, dict] = {
    # at the default N_end 4096: 174.08e6 steps, ~80 s on one core
    "savo-fast": {**_FAST, "steps": FAST_STEPS_PER_TERMINAL * Params.n_end},
    "paper": {},
    # the default preset, small: a first look within a minute
    "quick-preview": {
        **_FAST,
        "n_end": 256,
        "steps": FAST_STEPS_PER_TERMINAL * 256,
        "checkpoint_every_steps": 1_000_000,
    },
}

#: the preset a new run starts from in the GUI and the command line (``--preset paper`` for the
#: paper's method)
DEFAULT_PRESET = "savo-fast"
#: how the GUI names the presets
PRESET_LABELS = {
    "savo-fast": "SAVO fast (default)",
    "paper": "Paper",
    "quick-preview": "Quick preview",
}
#: presets whose schedule length is a number of steps per terminal: asking them for another
#: N_end scales the steps with it (the paper's preset keeps its fixed S)
STEPS_PER_TERMINAL = {
    "savo-fast": FAST_STEPS_PER_TERMINAL,
    "quick-preview": FAST_STEPS_PER_TERMINAL,
}


def preset(name: str, n_end: int | None = None) -> Params:
    """The named preset; with ``n_end``, for that many terminals (steps scaled with N_end where
    the preset's schedule is per terminal, :data:`STEPS_PER_TERMINAL`)."""
    try:
        overrides = dict(PRESETS[name])
    except KeyError as e:
        raise ParamError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}") from e
    if n_end is not None:
        overrides["n_end"] = n_end
        if name in STEPS_PER_TERMINAL:
            overrides["steps"] = int(STEPS_PER_TERMINAL[name] * n_end)
    return Params.from_dict(overrides)
