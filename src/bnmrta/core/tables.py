"""Conditional probability tables of the task networks, as one validated `TableSet`.

Every table is a numpy array whose last axis is the child's states and whose other axes are the
parents' states, in this fixed order (index 0 is always Yes / Good / the first value):

=====  ============================  =====================================================
node   array shape                   axes
=====  ============================  =====================================================
C      (4, 2, 2)                     A (0, 1, 2, more than 2), B (ST, MT), C
D      (2, n_cost_bins)              C, D
F      (n_cost_bins, n_battery, 2)   D, E, F            (one per task, or shared)
G      (2, 2, ..., 2, 2)             C, K1..Kk, G       (k skill conditions, in task order)
H      (2, 2, 2, 2)                  C, F, G, H
K      (2, 2)                        J (has the skill?), K  (one per skill name)
=====  ============================  =====================================================

Tables are looked up by *scope*: a task id first, then ``k=N`` (G only: tasks with N skills),
then ``*`` (every task). A table set may be marked ``normalised=False`` (the thesis-as-run H
table); loading one only by explicit name keeps it from being used by accident.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

ROW_TOLERANCE = 1e-9
N_COST_BINS = 15
COST_BIN_WIDTH = 3.0
BATTERY_EDGES = (2.0, 3.0, 4.0, 5.0)

A_STATES = ("0", "1", "2", "more than 2")
B_STATES = ("ST", "MT")
YES_NO = ("Yes", "No")
GOOD_BAD = ("Good", "Bad")


class TableError(ValueError):
    """A table that is malformed or not a probability distribution, naming set, node and row."""


def cost_bin(seconds: float | FloatArray, width: float = COST_BIN_WIDTH,
             n_bins: int = N_COST_BINS) -> NDArray[np.int64]:
    """Table 6.4's bins: index = min(floor(t / width), n_bins - 1).

    >>> cost_bin(np.array([0.0, 2.99, 3.0, 19.14, 60.0])).tolist()
    [0, 0, 1, 6, 14]
    """
    t = np.asarray(seconds, dtype=np.float64)
    return np.minimum(np.floor(np.maximum(t, 0.0) / width), n_bins - 1).astype(np.int64)


def battery_bin(volts: float | FloatArray,
                edges: tuple[float, ...] = BATTERY_EDGES) -> NDArray[np.int64]:
    """Table 6.5's bins (2-3 V, 3-4 V, 4-5 V); values outside are put in the nearest bin.

    >>> battery_bin(np.array([2.4, 3.3, 4.1, 6.0])).tolist()
    [0, 1, 2, 2]
    """
    v = np.asarray(volts, dtype=np.float64)
    idx = np.searchsorted(np.asarray(edges[1:-1]), v, side="right")
    return np.clip(idx, 0, len(edges) - 2).astype(np.int64)


def cost_bin_of(seconds: float, width: float = COST_BIN_WIDTH,
                n_bins: int = N_COST_BINS) -> int:
    """`cost_bin` of one finite cost as a plain int, without an array (a robot's bids).

    >>> [cost_bin_of(t) for t in (0.0, 2.99, 3.0, 19.14, 60.0, -1.0)]
    [0, 0, 1, 6, 14, 0]
    """
    q = max(seconds, 0.0) / width
    return n_bins - 1 if q >= n_bins else min(math.floor(q), n_bins - 1)


def battery_bin_of(volts: float, edges: tuple[float, ...] = BATTERY_EDGES) -> int:
    """`battery_bin` of one voltage as a plain int (the same comparisons, in `bisect`).

    >>> [battery_bin_of(v) for v in (2.4, 3.0, 3.3, 4.1, 6.0, 1.0)]
    [0, 1, 1, 2, 2, 0]
    """
    return min(max(bisect.bisect_right(edges[1:-1], volts), 0), len(edges) - 2)


def cost_bin_labels(n_bins: int = N_COST_BINS, width: float = COST_BIN_WIDTH) -> tuple[str, ...]:
    last = f"more than {(n_bins - 1) * width:g} s"
    return (*tuple(f"{i * width:g}-{(i + 1) * width:g} s" for i in range(n_bins - 1)), last)


def battery_labels(edges: tuple[float, ...] = BATTERY_EDGES) -> tuple[str, ...]:
    return tuple(f"{a:g}-{b:g} V" for a, b in itertools.pairwise(edges))


def expert_g(k: int) -> FloatArray:
    """Tables 6.10/6.14/6.17 generalised to k skills: all Good 0.9, b Bad 10^-(b+2), C=No 0.5."""
    if k < 1:
        raise ValueError("a task network needs at least one skill")
    g = np.empty((2,) + (2,) * k + (2,))
    for conds in itertools.product((0, 1), repeat=k):
        bad = sum(conds)
        yes = 0.9 if bad == 0 else 10.0 ** -(bad + 2)
        g[(0, *conds, 0)] = yes
        g[(0, *conds, 1)] = 1.0 - yes
        g[(1, *conds, 0)] = 0.5
        g[(1, *conds, 1)] = 0.5
    return g


def binary(p_yes: Any) -> FloatArray:
    """Stack P(first state) and its complement along a new last axis."""
    p = np.asarray(p_yes, dtype=np.float64)
    return np.stack([p, 1.0 - p], axis=-1)


@dataclass(frozen=True)
class TableSet:
    """All CPTs the task networks need, validated on construction.

    A table is looked up by the task's scope; a row that does not sum to one is refused with
    the set, node and row named:

    >>> ts = expert_tables()
    >>> ts.f_for("T1").shape, float(ts.f_for("T1")[0, 2, 0]), ts.g_for("T1", 2).shape
    ((15, 3, 2), 0.999, (2, 2, 2, 2))
    >>> bad = ts.h["*"].copy()
    >>> bad[0, 0, 0] = [0.9, 0.2]
    >>> ts.with_tables(h={"*": bad})
    Traceback (most recent call last):
    ...
    bnmrta.core.tables.TableError: table set 'expert', node H[*], row [0, 0, 0]: sums to 1.1, not 1
    """

    name: str
    c: FloatArray
    d: FloatArray
    f: Mapping[str, FloatArray]
    g: Mapping[str, FloatArray]
    h: Mapping[str, FloatArray]
    k: Mapping[str, FloatArray]
    k_failed: FloatArray
    normalised: bool = True
    g_rule: str | None = "expert"
    description: str = ""
    cost_bin_width: float = COST_BIN_WIDTH
    battery_edges: tuple[float, ...] = BATTERY_EDGES
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.validate()

    # ----------------------------------------------------------------- validation
    @property
    def n_cost_bins(self) -> int:
        return int(self.d.shape[1])

    @property
    def n_battery_bins(self) -> int:
        return len(self.battery_edges) - 1

    def _check(self, node: str, arr: FloatArray, shape: tuple[int, ...],
               may_be_unnormalised: bool = False) -> None:
        if arr.shape != shape:
            raise TableError(f"table set {self.name!r}, node {node}: shape {arr.shape}, "
                             f"expected {shape}")
        bad = ~np.isfinite(arr) | (arr < 0.0) | (arr > 1.0)
        if bad.any():
            idx = tuple(int(i) for i in np.argwhere(bad)[0])
            raise TableError(f"table set {self.name!r}, node {node}, entry {list(idx)}: "
                             f"{float(arr[idx]):g} is not a probability in [0, 1]")
        if may_be_unnormalised and not self.normalised:
            return
        sums = arr.sum(axis=-1)
        off = np.abs(sums - 1.0) > ROW_TOLERANCE
        if off.any():
            row = tuple(int(i) for i in np.argwhere(off)[0])
            raise TableError(f"table set {self.name!r}, node {node}, row {list(row)}: "
                             f"sums to {sums[row]:.12g}, not 1")

    def validate(self) -> None:
        edges = self.battery_edges
        if len(edges) < 2 or not all(isinstance(e, float | int) and not isinstance(e, bool)
                                     and math.isfinite(e) for e in edges):
            raise TableError(f"table set {self.name!r}, field battery_edges: needs at least two "
                             f"finite numbers (volts), not {list(edges)}")
        if any(b <= a for a, b in itertools.pairwise(edges)):
            raise TableError(f"table set {self.name!r}, field battery_edges: must increase "
                             f"strictly, not {list(edges)}")
        width = self.cost_bin_width
        if isinstance(width, bool) or not (isinstance(width, float | int) and math.isfinite(width)
                                           and width > 0):
            raise TableError(f"table set {self.name!r}, field cost_bin_width: must be a positive "
                             f"finite number (seconds), not {width!r}")
        if self.d.ndim != 2 or self.d.shape[1] < 1:
            raise TableError(f"table set {self.name!r}, node D: shape {self.d.shape}, expected "
                             "(2, number of cost bins)")
        nd, ne = self.n_cost_bins, self.n_battery_bins
        self._check("C", self.c, (4, 2, 2))
        self._check("D", self.d, (2, nd))
        if "*" not in self.f:
            raise TableError(f"table set {self.name!r}, node F: no shared ('*') table")
        if "*" not in self.h:
            raise TableError(f"table set {self.name!r}, node H: no shared ('*') table")
        for scope, arr in self.f.items():
            self._check(f"F[{scope}]", arr, (nd, ne, 2))
        for scope, arr in self.h.items():
            self._check(f"H[{scope}]", arr, (2, 2, 2, 2), may_be_unnormalised=True)
        for scope, arr in self.g.items():
            k = arr.ndim - 2
            if k < 1:
                raise TableError(f"table set {self.name!r}, node G[{scope}]: needs a skill axis")
            if scope.startswith("k=") and scope != f"k={k}":
                raise TableError(f"table set {self.name!r}, node G[{scope}]: has {k} skill axes")
            self._check(f"G[{scope}]", arr, (2,) * (k + 2))
        if "*" not in self.k:
            raise TableError(f"table set {self.name!r}, node K: no default ('*') skill table")
        for skill, arr in self.k.items():
            self._check(f"K[{skill}]", arr, (2, 2))
        self._check("K[failed]", self.k_failed, (2, 2))
        if self.g_rule not in (None, "expert"):
            raise TableError(f"table set {self.name!r}: unknown g_rule {self.g_rule!r}")

    # ----------------------------------------------------------------- look-ups
    def f_for(self, task_id: str) -> FloatArray:
        return self.f.get(task_id, self.f["*"])

    def h_for(self, task_id: str) -> FloatArray:
        return self.h.get(task_id, self.h["*"])

    def g_for(self, task_id: str, k: int) -> FloatArray:
        arr = self.g.get(task_id)
        if arr is not None:
            if arr.ndim - 2 != k:
                raise TableError(f"table set {self.name!r}, node G[{task_id}]: has "
                                 f"{arr.ndim - 2} skill axes, the task needs {k}")
            return arr
        arr = self.g.get(f"k={k}")
        if arr is not None:
            return arr
        if self.g_rule == "expert":
            return expert_g(k)
        raise TableError(f"table set {self.name!r}, node G: no table for {k} skills "
                         f"(task {task_id})")

    def k_for(self, skill: str) -> FloatArray:
        return self.k.get(skill, self.k["*"])

    def unused_k_tables(self, skills: Iterable[str]) -> tuple[str, ...]:
        """Skills with their own K table that are not in `skills` (a mission's catalogue) nor
        among the thesis's four, which every table set carries: such a table can never be used
        for that mission, and is often a misspelt skill name."""
        have = set(skills) | set(_BUILTIN_K)
        return tuple(s for s in self.k if s != "*" and s not in have)

    def with_tables(self, **changes: Any) -> TableSet:
        """A copy with some tables replaced (validated again)."""
        return replace(self, **changes)

    # ----------------------------------------------------------------- (de)serialisation
    def to_dict(self) -> dict[str, Any]:
        """Plain lists and numbers, the layout of a table-set file (see docs/tables-format.md)."""
        def full(a: FloatArray) -> Any:
            return np.asarray(a).tolist()

        return {
            "format": "bnmrta-tables/1",
            "name": self.name,
            "description": self.description,
            "normalised": self.normalised,
            "g_rule": self.g_rule,
            "cost_bin_width": self.cost_bin_width,
            "battery_edges": list(self.battery_edges),
            "C": full(self.c),
            "D": full(self.d),
            "F": {s: full(a) for s, a in self.f.items()},
            "G": {s: full(a) for s, a in self.g.items()},
            "H": {s: full(a) for s, a in self.h.items()},
            "K": {s: full(a) for s, a in self.k.items()},
            "K_failed": full(self.k_failed),
            **({"meta": dict(self.meta)} if self.meta else {}),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, name: str | None = None,
                  partial: bool = False) -> TableSet:
        """Build from the file layout; each table is a full nested list, or `{yes: ...}` for a
        binary child whose complement is implied.

        Types are strict: a probability is a number (never "0.5" or true), `normalised` a
        boolean. C and D must be given unless `partial` (a built-in set documented as taking
        them from the expert tables); F, H and K fall back per scope to the expert tables."""
        if not isinstance(data, Mapping):
            raise TableError(f"table set {name or 'tables'!r}: expected a mapping at the top "
                             "level")
        raw_name = data.get("name", "tables")
        if not isinstance(raw_name, str):
            raise TableError(f"table set: field name must be a string, not {raw_name!r}")
        label = name or raw_name
        fmt = data.get("format", "bnmrta-tables/1")
        if fmt != "bnmrta-tables/1":
            raise TableError(f"table set {label!r}, field format: unknown format {fmt!r}")
        known = {"format", "name", "description", "normalised", "g_rule", "cost_bin_width",
                 "battery_edges", "C", "D", "F", "G", "H", "K", "K_failed", "meta"}
        for key in data:
            if key not in known:
                raise TableError(f"table set {label!r}: unknown field {key!r}")

        def arr(node: str, v: Any) -> FloatArray:
            yes = isinstance(v, Mapping) and len(v) == 1 and _is_yes(next(iter(v)))
            body = next(iter(v.values())) if yes else v
            bad = _not_a_number(body)
            if bad is not None:
                raise TableError(f"table set {label!r}, node {node}: not a numeric table "
                                 f"({bad!r} is not a number)")
            try:
                out = np.asarray(body, dtype=np.float64)
            except (TypeError, ValueError) as e:
                raise TableError(f"table set {label!r}, node {node}: not a numeric table "
                                 f"({e})") from None
            return binary(out) if yes else out

        def scoped(node: str) -> dict[str, FloatArray]:
            v = data.get(node)
            if v is None:
                return {}
            if not isinstance(v, Mapping) or any(_is_yes(key) for key in v):
                return {"*": arr(node, v)}
            return {str(s): arr(f"{node}[{s}]", t) for s, t in v.items()}

        base = expert_tables()
        width = data.get("cost_bin_width", COST_BIN_WIDTH)
        if _not_a_number(width) is not None or isinstance(width, list):
            raise TableError(f"table set {label!r}, field cost_bin_width: must be a number, not "
                             f"{width!r}")
        raw_edges = data.get("battery_edges", BATTERY_EDGES)
        if not isinstance(raw_edges, list | tuple) or _not_a_number(list(raw_edges)) is not None \
                or any(isinstance(x, list) for x in raw_edges):
            raise TableError(f"table set {label!r}, field battery_edges: must be a list of "
                             f"numbers, not {raw_edges!r}")
        edges = tuple(float(x) for x in raw_edges)
        normalised = data.get("normalised", True)
        if not isinstance(normalised, bool):
            raise TableError(f"table set {label!r}, field normalised: must be true or false, "
                             f"not {normalised!r}")
        g_rule = data.get("g_rule", "expert")
        if g_rule is not None and not isinstance(g_rule, str):
            raise TableError(f"table set {label!r}, field g_rule: must be 'expert' or null, not "
                             f"{g_rule!r}")
        description = data.get("description", "")
        if not isinstance(description, str):
            raise TableError(f"table set {label!r}, field description: must be a string")
        meta = data.get("meta", {})
        if not isinstance(meta, Mapping):
            raise TableError(f"table set {label!r}, field meta: must be a mapping")
        if not partial:
            for node, what in (("C", "P(C | A, B)"), ("D", "P(D | C)")):
                if node not in data:
                    raise TableError(f"table set {label!r}, node {node}: missing ({what}); a "
                                     "table file gives C and D in full (`bnmrta tables expert "
                                     "--out FILE` writes a complete set to start from)")
        k_tabs = scoped("K")
        if "*" in k_tabs and "K" in data and not isinstance(data["K"], Mapping):
            raise TableError(f"table set {label!r}, node K: give one table per skill name")
        return cls(
            name=label,
            description=description,
            normalised=normalised,
            g_rule=g_rule,
            cost_bin_width=float(width),
            battery_edges=edges,
            c=arr("C", data["C"]) if "C" in data else base.c,
            d=arr("D", data["D"]) if "D" in data else base.d,
            f={**base.f, **scoped("F")},
            g=scoped("G"),
            h={**base.h, **scoped("H")},
            k={**base.k, **k_tabs},
            k_failed=arr("K_failed", data["K_failed"]) if "K_failed" in data else base.k_failed,
            meta=dict(meta),
        )


#: The skills whose K tables every built-in set has (the thesis's four).
_BUILTIN_K = ("driving", "camera", "arm", "sensor")


def _not_a_number(v: Any) -> Any:
    """The first leaf of a nested list that is not an int or a float (bools and strings are
    not numbers here, though numpy would convert them), or None when all are."""
    stack = [v]
    while stack:
        x = stack.pop()
        if isinstance(x, list | tuple):
            stack.extend(reversed(x))
        elif isinstance(x, bool) or not isinstance(x, int | float):
            return x
        elif isinstance(x, int) and abs(x) > 2**1023:
            return x  # beyond any float
    return None


def _is_yes(key: Any) -> bool:
    """The `yes:` shorthand key; YAML 1.1 reads a bare `yes` as the boolean True."""
    return key is True or key == "yes"


def _expert_f() -> FloatArray:
    """Table 6.6: 0.05 lower per cost bin, one step higher per volt bin, 0.999 at the top."""
    yes = np.empty((N_COST_BINS, 3))
    for d in range(N_COST_BINS):
        for e in range(3):
            yes[d, e] = 0.9 + 0.05 * e - 0.05 * d
    yes[0, 2] = 0.999
    return binary(np.round(yes, 6))


def expert_tables() -> TableSet:
    """The expert tables of Chapter 6 (Tables 6.3-6.17), normalised.

    >>> ts = expert_tables()
    >>> ts.name, ts.normalised, float(ts.c[1, 1, 0]), float(ts.h_for("T1")[0, 0, 0, 0])
    ('expert', True, 0.7, 0.9)
    """
    c_yes = np.array([[0.9, 0.9], [0.1, 0.7], [0.01, 0.5], [0.001, 0.3]])
    h_yes = np.full((2, 2, 2), 0.001)
    h_yes[0, 0, 0] = 0.9
    h_yes[0, 0, 1] = 0.01
    h_yes[0, 1, 0] = 0.01
    k_tabs = {s: binary([0.9, 0.001]) for s in ("*", "camera", "arm", "sensor")}
    k_tabs["driving"] = binary([0.8, 0.001])
    return TableSet(
        name="expert",
        description="Expert tables of thesis Chapter 6 (Tables 6.3-6.17); G generalised to "
                    "any number of skills.",
        c=binary(c_yes),
        d=np.full((2, N_COST_BINS), 1.0 / N_COST_BINS),
        f={"*": _expert_f()},
        g={"k=1": expert_g(1), "k=2": expert_g(2), "k=3": expert_g(3)},
        h={"*": binary(h_yes)},
        k=k_tabs,
        k_failed=binary([0.001, 0.001]),
    )


def thesis_as_run_tables() -> TableSet:
    """The H table the thesis's own code used: P(H=No | C=Yes, F=Yes, G=No) and
    P(H=No | C=Yes, F=No, G=Yes) are 0.09 instead of 0.99 (docs/reproducing.md §2.2).
    Its rows do not sum to one; it exists only to reproduce Chapters 8-9 digit for digit.

    >>> ts = thesis_as_run_tables()
    >>> ts.normalised, ts.h["*"][0, 0, 1].tolist()
    (False, [0.01, 0.09])
    """
    base = expert_tables()
    h = base.h["*"].copy()
    h[0, 0, 1, 1] = 0.09
    h[0, 1, 0, 1] = 0.09
    return replace(base, name="thesis-as-run", normalised=False, h={"*": h},
                   description="Chapter 6 tables with the faulty H table of the thesis's code "
                               "(two H=No entries 0.09 instead of 0.99). Rows do not sum to one.")
