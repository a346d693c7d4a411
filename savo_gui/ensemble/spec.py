"""What an ensemble is: seeds x parameter sets, written to (and read from) ``ensemble.toml``.

An ensemble is the Cartesian product of the swept parameter values (the *parameter sets*)
with a list of seeds (the paper, "Outline of the algorithm" and the runs that follow it:
several anneals per parameter set, each with a different random number seed). Every member
is an ordinary run directory (docs/run-directory.md) at ``members/<set>/seed-<NNNN>`` under
the ensemble folder; ``ensemble.toml`` holds everything needed to rebuild the list, and the
ensemble's tissue is kept beside it as ``tissue.nii.gz``.

>>> spec = EnsembleSpec(tissue, root_mm, base=Params(n_end=256), seeds=parse_seeds("0-3"),
...                     sweep=parse_sweeps(["gamma=3.0,3.2"]))
>>> [m.name for m in spec.members()][:2]
['gamma=3.0/seed-0000', 'gamma=3.0/seed-0001']
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tomli_w
import tomllib

from .. import __version__
from ..core.params import ParamError, Params
from ..core.tissue import Tissue
from ..model.forest import ROOT_NAME, Inlet, InletError, check_inlets

__all__ = [
    "EnsembleSpec",
    "EnsembleError",
    "Member",
    "parse_seeds",
    "parse_sweeps",
    "tissue_digest",
    "recorded_identity",
    "SPEC_FILE",
    "TISSUE_FILE",
    "MEMBERS_DIR",
]

SPEC_FILE = "ensemble.toml"
TISSUE_FILE = "tissue.nii.gz"
MEMBERS_DIR = "members"
SPEC_FORMAT = 1
#: most seeds one ``--seeds`` range may expand to (a typo such as 0-1e9 fails clearly)
MAX_SEEDS = 100_000


class EnsembleError(RuntimeError):
    """An ensemble cannot be specified, created or resumed; the message says why."""


def parse_seeds(text: str) -> list[int]:
    """Seeds from ``"0-15"``, ``"3"`` or ``"0-3,8,10-11"`` (ranges include both ends).

    Returns the seeds in the order written, without repeats.

    Raises
    ------
    EnsembleError
        On anything else (negative seeds, reversed ranges, repeats, empty parts).
    """
    out: list[int] = []
    for part in str(text).replace(" ", "").split(","):
        if not part:
            raise EnsembleError(f"--seeds {text!r}: empty item (write e.g. 0-15 or 0,3,5-7)")
        lo_s, dash, hi_s = part.partition("-")
        try:
            lo = int(lo_s)
            hi = int(hi_s) if dash else lo
        except ValueError as e:
            raise EnsembleError(
                f"--seeds {text!r}: {part!r} is not a seed or a range A-B of whole numbers"
            ) from e
        if lo < 0 or hi < lo:
            raise EnsembleError(f"--seeds {text!r}: range {part!r} must be A-B with 0 <= A <= B")
        if hi - lo + 1 + len(out) > MAX_SEEDS:
            raise EnsembleError(f"--seeds {text!r}: more than {MAX_SEEDS} seeds")
        for s in range(lo, hi + 1):
            if s in out:
                raise EnsembleError(f"--seeds {text!r}: seed {s} is listed twice")
            out.append(s)
    return out


def _number(name: str, text: str, want_int: bool):
    try:
        v = float(text.replace("_", ""))
    except ValueError as e:
        raise EnsembleError(f"--sweep {name}: {text!r} is not a number") from e
    if want_int:
        if not math.isfinite(v) or v != int(v):
            raise EnsembleError(f"--sweep {name}: {text!r} must be a whole number")
        return int(v)
    return v


def parse_sweeps(items) -> dict[str, list]:
    """``["gamma=3.0,3.2", "r_ex_m=5e-5,1.5e-4"]`` -> ``{"gamma": [3.0, 3.2], ...}``.

    Names are fields of :class:`~savo_gui.core.params.Params` (SI units, as in ``--set``);
    whole-number fields (``n_end``, ``steps``, ...) take whole numbers, named choices
    (``t_schedule=paper,measured``) their names. Values are checked
    against the parameter's range later, per parameter set (a bad set fails alone).
    """
    sweep: dict[str, list] = {}
    names = Params.names()
    for item in items or ():
        name, eq, values = str(item).partition("=")
        name = name.strip()
        if not eq or not values.strip():
            raise EnsembleError(f"--sweep expects NAME=V1,V2,..., got {item!r}")
        if name not in names:
            raise EnsembleError(
                f"--sweep {name}: not a parameter; known: {', '.join(sorted(names))}"
            )
        if name in sweep:
            raise EnsembleError(f"--sweep {name} is given twice; list all its values in one")
        info = Params.describe(name)
        if info.get("choices"):  # a named choice, e.g. t_schedule=paper,measured
            vals = [v.strip() for v in values.split(",")]
        else:
            want_int = info["type"] in (int, "int")
            vals = [_number(name, v.strip(), want_int) for v in values.split(",")]
        if len(set(vals)) != len(vals):
            raise EnsembleError(f"--sweep {name}: a value is listed twice")
        sweep[name] = vals
    return sweep


def _value_label(v) -> str:
    return str(v) if isinstance(v, int | str) else repr(float(v))


def tissue_digest(tissue: Tissue) -> str:
    """SHA-256 of the label array (uint8), its shape and the affine (float64): the tissue's
    identity, as recorded in ``ensemble.toml``."""
    h = hashlib.sha256()
    h.update(np.asarray(tissue.shape, np.int64).tobytes())
    h.update(np.ascontiguousarray(tissue.labels, dtype=np.uint8).tobytes())
    h.update(np.ascontiguousarray(tissue.affine, dtype=np.float64).tobytes())
    return h.hexdigest()


@dataclass(frozen=True)
class Member:
    """One anneal of the ensemble: a parameter set and a seed.

    ``params`` is None when the set's values are invalid; ``problem`` then says why (the
    member is reported as failed and never run).
    """

    name: str
    set_index: int
    set_label: str
    seed: int
    overrides: dict
    params: Params | None
    problem: str = ""

    @property
    def relpath(self) -> str:
        return f"{MEMBERS_DIR}/{self.name}"


@dataclass
class EnsembleSpec:
    """The full specification of an ensemble (what ``ensemble.toml`` records).

    Parameters
    ----------
    tissue : Tissue
        Annealed by every member.
    root_mm : (3,) world RAS mm
        The first inlet's position (the root of a one-inlet ensemble).
    base : Params
        Every parameter that is not swept.
    seeds : list of int
    sweep : dict name -> list of values
        Swept parameters, in order; the parameter sets are their Cartesian product (the first
        name varies slowest).
    tissue_source : str
        Where the tissue came from (``"demo"`` or the file given), for people reading the file.
    command : str
        The command line, for people reading the file.
    inlets : tuple of Inlet, optional
        Every member's inlets (default: one named "root" at ``root_mm``).
    """

    tissue: Tissue
    root_mm: tuple
    base: Params
    seeds: list[int]
    sweep: dict[str, list] = field(default_factory=dict)
    tissue_source: str = ""
    command: str = ""
    inlets: tuple = ()

    def __post_init__(self):
        if not self.inlets:
            root = np.asarray(self.root_mm, float).reshape(3)
            self.inlets = (Inlet(ROOT_NAME, root),)
        try:
            self.inlets = check_inlets(self.inlets)
        except InletError as e:
            raise EnsembleError(str(e)) from e
        self.root_mm = tuple(float(v) for v in self.inlets[0].xyz_mm)
        self.seeds = [int(s) for s in self.seeds]
        if not self.seeds:
            raise EnsembleError("an ensemble needs at least one seed")
        if len(set(self.seeds)) != len(self.seeds):
            raise EnsembleError("a seed is listed twice")
        self.sweep = {k: list(v) for k, v in self.sweep.items()}
        for k, v in self.sweep.items():
            if k not in Params.names():
                raise EnsembleError(f"sweep {k}: not a parameter")
            if not v:
                raise EnsembleError(f"sweep {k}: no values")

    # ------------------------------------------------------------------ members
    def parameter_sets(self) -> list[tuple[str, dict]]:
        """``(label, overrides)`` for every parameter set, in order."""
        if not self.sweep:
            return [("base", {})]
        names = list(self.sweep)
        out = []
        for combo in itertools.product(*(self.sweep[n] for n in names)):
            over = dict(zip(names, combo))
            label = ",".join(f"{n}={_value_label(v)}" for n, v in over.items())
            out.append((label, over))
        return out

    def members(self) -> list[Member]:
        out = []
        for k, (label, over) in enumerate(self.parameter_sets()):
            try:
                params, problem = Params.from_dict(over, base=self.base), ""
            except ParamError as e:
                params, problem = None, str(e)
            for s in self.seeds:
                out.append(Member(f"{label}/seed-{s:04d}", k, label, s, over, params, problem))
        return out

    # ------------------------------------------------------------------ ensemble.toml
    def identity(self) -> dict:
        """What must match for a rerun on the same folder to be a resume."""
        return {
            "seeds": list(self.seeds),
            "root_mm": list(self.root_mm),
            "inlets": [i.to_dict() for i in self.inlets],
            "tissue_sha256": tissue_digest(self.tissue),
            "sweep": {k: list(v) for k, v in self.sweep.items()},
            "params": self.base.to_dict(),
        }

    def to_toml(self) -> str:
        ident = self.identity()
        doc = {
            "ensemble": {
                "format": SPEC_FORMAT,
                "code_version": __version__,
                "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                "command": self.command,
                "seeds": ident["seeds"],
                "root_mm": ident["root_mm"],
                "tissue_file": TISSUE_FILE,
                "tissue_source": self.tissue_source,
                "tissue_sha256": ident["tissue_sha256"],
                "members_dir": MEMBERS_DIR,
            },
            "inlets": ident["inlets"],
            "sweep": ident["sweep"],
            "params": ident["params"],
            "members": [
                {
                    "dir": m.relpath,
                    "set": m.set_index,
                    "seed": m.seed,
                    "overrides": dict(m.overrides),
                    **({"problem": m.problem} if m.problem else {}),
                }
                for m in self.members()
            ],
        }
        return tomli_w.dumps(doc)

    @classmethod
    def read_toml(cls, path, tissue: Tissue | None = None) -> EnsembleSpec:
        """Read ``ensemble.toml``; the tissue is loaded from its ``tissue_file`` unless given."""
        path = Path(path)
        try:
            doc = tomllib.loads(path.read_text())
            ens = doc["ensemble"]
            if int(ens.get("format", 0)) != SPEC_FORMAT:
                raise EnsembleError(
                    f"{path}: ensemble format {ens.get('format')} is not supported "
                    f"(expected {SPEC_FORMAT})"
                )
            base = Params.from_dict(doc["params"])
            if tissue is None:
                from ..io.volumes import load_labels_nifti

                tissue = load_labels_nifti(path.parent / ens.get("tissue_file", TISSUE_FILE))
            spec = cls(
                tissue=tissue,
                root_mm=ens["root_mm"],
                base=base,
                seeds=ens["seeds"],
                sweep=doc.get("sweep", {}),
                tissue_source=ens.get("tissue_source", ""),
                command=ens.get("command", ""),
                inlets=tuple(Inlet.from_dict(d) for d in doc.get("inlets", ())),
            )
        except (OSError, tomllib.TOMLDecodeError, KeyError, ParamError, ValueError) as e:
            raise EnsembleError(f"{path}: unreadable ensemble specification ({e})") from e
        if tissue_digest(spec.tissue) != ens["tissue_sha256"]:
            raise EnsembleError(f"{path}: its tissue file does not match tissue_sha256")
        return spec

    def differences(self, other: EnsembleSpec | dict) -> list[str]:
        """Human-readable reasons why ``other`` (a spec, or the identity recorded in an
        ``ensemble.toml``, see :func:`recorded_identity`) is not this ensemble."""
        a = self.identity()
        b = other if isinstance(other, dict) else other.identity()
        out = []
        if a["tissue_sha256"] != b["tissue_sha256"]:
            out.append("the tissue differs")
        if not np.allclose(a["root_mm"], b["root_mm"], atol=1e-9, rtol=0):
            out.append(f"root {a['root_mm']} vs {b['root_mm']}")
        elif a.get("inlets") != b.get("inlets"):
            out.append(
                f"inlets {', '.join(i['name'] for i in a['inlets'])} vs "
                f"{', '.join(i['name'] for i in b['inlets'])}"
            )
        if a["seeds"] != b["seeds"]:
            out.append(f"seeds {_short(a['seeds'])} vs {_short(b['seeds'])}")
        if a["sweep"] != b["sweep"]:
            out.append(f"sweep {a['sweep']} vs {b['sweep']}")
        for k in Params.names():
            if a["params"].get(k) != b["params"].get(k):
                out.append(f"{k} {a['params'].get(k)!r} vs {b['params'].get(k)!r}")
        return out


def recorded_identity(path) -> dict:
    """The identity (see :meth:`EnsembleSpec.identity`) recorded in an ``ensemble.toml``,
    with the base parameters completed by today's defaults for names it does not have."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
        ens = doc["ensemble"]
        return {
            "seeds": [int(s) for s in ens["seeds"]],
            "root_mm": [float(v) for v in ens["root_mm"]],
            "inlets": doc.get("inlets")
            or [Inlet(ROOT_NAME, [float(v) for v in ens["root_mm"]]).to_dict()],
            "tissue_sha256": str(ens["tissue_sha256"]),
            "sweep": {k: list(v) for k, v in doc.get("sweep", {}).items()},
            "params": Params.from_dict(doc["params"]).to_dict(),
        }
    except (OSError, tomllib.TOMLDecodeError, KeyError, ParamError, ValueError) as e:
        raise EnsembleError(f"{path}: unreadable ensemble specification ({e})") from e


def _short(seeds: list[int]) -> str:
    if len(seeds) > 1 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}-{seeds[-1]}"
    return ",".join(map(str, seeds))
