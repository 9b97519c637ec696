"""The Selection Stage's input: who bids what on which task, and what each task needs.

An `AllocationProblem` is plain data, validated once so that every solver (exact, brute force,
baselines) can trust it. It owns the two derived facts that every solver must agree on, so that
they compare like with like:

* `q`, the rates as integers in units of 10**-decimals. Eq. 6.8 is compared on these, exactly,
  in integer arithmetic. Comparing floats instead would make a tie such as 0.35 + 0.45 against
  0.40 + 0.40 depend on binary rounding; the thesis prints six decimals, so by default rates that
  agree to six decimals are equal and the robot-order tie-break decides (docs/allocation.md).
* `eligible`, Rule III: robot r may take task t only when its rate exceeds the threshold (on the
  same integer grid) and `allowed[r, t]` (false for failed robots when built from a mission).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from bnmrta.core.numbers import parse_decimal

if TYPE_CHECKING:
    from bnmrta.core.domain import Mission, Task

FloatMatrix = NDArray[np.float64]
IntMatrix = NDArray[np.int64]
BoolMatrix = NDArray[np.bool_]

#: A team requirement as users write it: a robot count, or the exact robots (an `all:SKILL` task
#: resolved over the working robots that have the skill).
TeamSpec = int | Sequence[str]

DEFAULT_THRESHOLD = 0.05
DEFAULT_DECIMALS = 6


@dataclass(frozen=True, eq=False)
class AllocationProblem:
    """Robots x tasks success rates plus each task's team requirement and priority.

    `team_size[t]` is the number of robots task t takes (all or nothing, Rule II).
    `fixed_team[t]` is None for a count task, or the robot indices an `all:SKILL` task must take
    together (then `team_size[t] == len(fixed_team[t])`; an empty team can never be staffed).
    `priority[t]` is a rank, 0 the highest (Rule VI).

    Three robots, a high-priority SR task and a medium-priority task for two robots; Robot 3's
    0.04 is below the threshold, so it may not take T2:

    >>> p = AllocationProblem.build(["R1", "R2", "R3"], ["T1", "T2"],
    ...                             [[0.9, 0.8], [0.85, 0.1], [0.6, 0.04]],
    ...                             teams=[1, 2], priorities=[0, 1])
    >>> p.team_size, p.eligible.tolist()
    ((1, 2), [[True, True], [True, True], [True, False]])
    """

    robots: tuple[str, ...]
    tasks: tuple[str, ...]
    rates: FloatMatrix
    team_size: tuple[int, ...]
    fixed_team: tuple[tuple[int, ...] | None, ...]
    priority: tuple[int, ...]
    threshold: float = DEFAULT_THRESHOLD
    decimals: int = DEFAULT_DECIMALS
    allowed: BoolMatrix | None = field(default=None)

    def __post_init__(self) -> None:
        _check_ids("robot", self.robots)
        _check_ids("task", self.tasks)
        n_r, n_t = len(self.robots), len(self.tasks)
        rates = np.array(self.rates, dtype=np.float64, copy=True)
        if rates.shape != (n_r, n_t):
            raise ValueError(f"rates have shape {rates.shape}, expected (robots, tasks) = "
                             f"{(n_r, n_t)}")
        bad = ~np.isfinite(rates) | (rates < 0.0) | (rates > 1.0)
        if bad.any():
            r, t = (int(i) for i in np.argwhere(bad)[0])
            raise ValueError(f"rate of robot {self.robots[r]} for task {self.tasks[t]} is "
                             f"{float(rates[r, t])!r}; success rates must be numbers in [0, 1]")
        rates.setflags(write=False)
        object.__setattr__(self, "rates", rates)
        for name, seq in (("team_size", self.team_size), ("fixed_team", self.fixed_team),
                          ("priority", self.priority)):
            if len(seq) != n_t:
                raise ValueError(f"{name} has {len(seq)} entries for {n_t} tasks")
        for t, (k, team) in enumerate(zip(self.team_size, self.fixed_team, strict=True)):
            if team is None:
                if not isinstance(k, int | np.integer) or k < 1:
                    raise ValueError(f"task {self.tasks[t]}: a task needs at least one robot, "
                                     f"not {k!r}")
            else:
                if len(set(team)) != len(team) or any(not 0 <= i < n_r for i in team):
                    raise ValueError(f"task {self.tasks[t]}: its fixed team must name distinct "
                                     f"robots of the problem")
                if k != len(team):
                    raise ValueError(f"task {self.tasks[t]}: team_size {k} but the fixed team "
                                     f"has {len(team)} robots")
        if any(not isinstance(p, int | np.integer) or p < 0 for p in self.priority):
            raise ValueError("priorities must be ranks 0, 1, 2, ... (0 = highest)")
        if not (isinstance(self.threshold, float | int) and 0.0 <= self.threshold < 1.0):
            raise ValueError(f"threshold must be in [0, 1), not {self.threshold!r}")
        if not (isinstance(self.decimals, int) and 0 <= self.decimals <= 9):
            raise ValueError(f"decimals must be an integer in 0..9, not {self.decimals!r}")
        if self.allowed is not None:
            allowed = np.array(self.allowed, dtype=np.bool_, copy=True)
            if allowed.shape != (n_r, n_t):
                raise ValueError(f"allowed has shape {allowed.shape}, expected {(n_r, n_t)}")
            allowed.setflags(write=False)
            object.__setattr__(self, "allowed", allowed)

    # ----------------------------------------------------------------- constructors

    @classmethod
    def build(cls, robots: Sequence[str], tasks: Sequence[str], rates: object,
              teams: Sequence[TeamSpec] | None = None, priorities: Sequence[int] | None = None,
              *, threshold: float = DEFAULT_THRESHOLD, decimals: int = DEFAULT_DECIMALS,
              allowed: object = None) -> AllocationProblem:
        """The friendly constructor: teams as counts or robot-id lists, SR and one priority by
        default."""
        robots_t = tuple(str(r) for r in robots)
        tasks_t = tuple(str(t) for t in tasks)
        _check_ids("robot", robots_t)
        index = {r: i for i, r in enumerate(robots_t)}
        sizes: list[int] = []
        fixed: list[tuple[int, ...] | None] = []
        specs: Sequence[TeamSpec] = teams if teams is not None else [1] * len(tasks_t)
        if len(specs) != len(tasks_t):
            raise ValueError(f"teams has {len(specs)} entries for {len(tasks_t)} tasks")
        for t, spec in enumerate(specs):
            if isinstance(spec, bool):
                raise ValueError(f"task {tasks_t[t]}: team must be a count or robot ids")
            if isinstance(spec, int | np.integer):
                sizes.append(int(spec))
                fixed.append(None)
                continue
            if isinstance(spec, str):
                raise ValueError(f"task {tasks_t[t]}: give a fixed team as a list of robot ids, "
                                 f"not the string {spec!r}")
            members: list[int] = []
            for rid in spec:
                if rid not in index:
                    raise ValueError(f"task {tasks_t[t]}: unknown robot {rid!r} in its team")
                members.append(index[rid])
            team = tuple(sorted(members))
            sizes.append(len(team))
            fixed.append(team)
        prios = tuple(int(p) for p in priorities) if priorities is not None else (0,) * len(tasks_t)
        allowed_arr = None if allowed is None else np.asarray(allowed, dtype=np.bool_)
        return cls(robots=robots_t, tasks=tasks_t, rates=np.asarray(rates, dtype=np.float64),
                   team_size=tuple(sizes), fixed_team=tuple(fixed), priority=prios,
                   threshold=float(threshold), decimals=decimals, allowed=allowed_arr)

    @classmethod
    def from_mission(cls, mission: Mission, tasks: Sequence[Task], rates: object,
                     robot_ids: Sequence[str] | None = None, *,
                     decimals: int = DEFAULT_DECIMALS) -> AllocationProblem:
        """The offered `tasks` of `mission` against its robots (rows of `rates` in `robot_ids`
        order, the mission's order by default).

        Failed robots take nothing; `all:SKILL` takes every working robot with the skill among
        the rows. Tasks in progress are simply offered again (Sec. 9.5).

        >>> from bnmrta.core.domain import Mission, Robot, Task
        >>> cam = ("driving", "camera")
        >>> m = Mission(robots=[Robot(id="R1", skills=cam, battery=3.3, position=(0, 0)),
        ...                     Robot(id="R2", skills=cam, battery=3.3, position=(0, 0),
        ...                           failed=True),
        ...                     Robot(id="R3", skills=cam, battery=3.3, position=(0, 0))],
        ...             tasks=[Task(id="T7", robots="all:camera", skills=cam, target=(1, 1))])
        >>> p = AllocationProblem.from_mission(m, m.tasks, [[0.5], [0.6], [0.7]])
        >>> [[p.robots[r] for r in team] for team in p.fixed_team if team is not None]
        [['R1', 'R3']]
        """
        from bnmrta.core.domain import skill_works

        ids = tuple(robot_ids) if robot_ids is not None else tuple(r.id for r in mission.robots)
        known = {r.id for r in mission.robots}
        for rid in ids:
            if rid not in known:
                raise ValueError(f"robot {rid!r} is not in mission {mission.name!r}")
        robots = [mission.robot(rid) for rid in ids]
        teams: list[TeamSpec] = []
        for task in tasks:
            if task.robots.all_with is not None:
                skill = task.robots.all_with
                teams.append([r.id for r in robots if skill_works(r, skill)])
            else:
                assert task.robots.count is not None
                teams.append(task.robots.count)
        allowed = np.ones((len(robots), len(tasks)), dtype=np.bool_)
        for i, r in enumerate(robots):
            if r.failed:
                allowed[i, :] = False
        return cls.build(ids, [t.id for t in tasks], rates, teams,
                         [t.priority.rank for t in tasks], threshold=mission.threshold,
                         decimals=decimals, allowed=allowed)

    @classmethod
    def from_csv_text(cls, text: str, teams: Mapping[str, TeamSpec] | None = None,
                      priorities: Mapping[str, int] | None = None, *,
                      threshold: float = DEFAULT_THRESHOLD,
                      decimals: int = DEFAULT_DECIMALS) -> AllocationProblem:
        """A rate table laid out like the thesis's (`robot,T1,T3,...`); tasks not named in
        `teams` are SR, tasks not in `priorities` get rank 0.

        >>> p = AllocationProblem.from_csv_text("robot,T1,T4\\nR1,0.6,0.5\\nR2,0.7,0.4\\n",
        ...                                     teams={"T4": 2})
        >>> p.robots, p.tasks, p.team_size, p.priority
        (('R1', 'R2'), ('T1', 'T4'), (1, 2), (0, 0))
        """
        robots, tasks, rates = read_rates_csv(text)
        team_map = dict(teams or {})
        prio_map = dict(priorities or {})
        for name, m in (("teams", team_map), ("priorities", prio_map)):
            for tid in m:
                if tid not in tasks:
                    raise ValueError(f"{name} names task {tid!r}, which the table lacks")
        return cls.build(robots, tasks, rates, [team_map.get(t, 1) for t in tasks],
                         [prio_map.get(t, 0) for t in tasks], threshold=threshold,
                         decimals=decimals)

    # ----------------------------------------------------------------- derived data

    @property
    def n_robots(self) -> int:
        return len(self.robots)

    @property
    def n_tasks(self) -> int:
        return len(self.tasks)

    @cached_property
    def scale(self) -> int:
        """Integer units per 1.0 of success rate."""
        return int(10 ** self.decimals)

    @cached_property
    def q(self) -> IntMatrix:
        """Rates on the integer grid that every comparison uses."""
        out = np.rint(self.rates * self.scale).astype(np.int64)
        out.setflags(write=False)
        return out

    @cached_property
    def q_threshold(self) -> int:
        return round(self.threshold * self.scale)

    @cached_property
    def eligible(self) -> BoolMatrix:
        """Rule III (and `allowed`): may robot r take task t at all?"""
        ok = self.q > self.q_threshold
        if self.allowed is not None:
            ok &= self.allowed
        for t, team in enumerate(self.fixed_team):
            if team is not None:
                members = np.zeros(self.n_robots, dtype=np.bool_)
                members[list(team)] = True
                ok[~members, t] = False
        ok.setflags(write=False)
        return ok

    @cached_property
    def staffable(self) -> tuple[bool, ...]:
        """Could the task be staffed if it had every robot to itself?"""
        out = []
        for t in range(self.n_tasks):
            team = self.fixed_team[t]
            if team is None:
                out.append(int(self.eligible[:, t].sum()) >= self.team_size[t])
            else:
                out.append(len(team) > 0 and bool(self.eligible[list(team), t].all()))
        return tuple(out)

    @cached_property
    def levels(self) -> tuple[int, ...]:
        """The priority ranks present, highest priority (lowest rank) first."""
        return tuple(sorted(set(self.priority)))

    @cached_property
    def lcm(self) -> int:
        """Common denominator of the team sizes: Eq. 6.8 times this is an integer on `q`."""
        out = 1
        for t in range(self.n_tasks):
            if self.team_size[t] > 0:
                out = math.lcm(out, self.team_size[t])
        return out

    @property
    def is_single_robot(self) -> bool:
        """Every task takes exactly one robot chosen freely (no MR, no `all:` task)."""
        return all(k == 1 and f is None for k, f in zip(self.team_size, self.fixed_team,
                                                         strict=True))

    def weight(self, r: int, t: int) -> int:
        """Robot r's share of Eq. 6.8 on task t, in units of 1 / (scale * lcm)."""
        return int(self.q[r, t]) * (self.lcm // self.team_size[t])

    def check(self, teams: Mapping[int, Sequence[int]]) -> None:
        """Raise ValueError unless `teams` (task index -> robot indices) obeys Rules I-III."""
        seen: dict[int, int] = {}
        for t, team in teams.items():
            if not 0 <= t < self.n_tasks:
                raise ValueError(f"no task with index {t}")
            members = sorted(team)
            if len(set(members)) != len(members):
                raise ValueError(f"task {self.tasks[t]}: a robot listed twice")
            if len(members) != self.team_size[t] or len(members) == 0:
                raise ValueError(f"Rule II: task {self.tasks[t]} takes {self.team_size[t]} "
                                 f"robots, not {len(members)}")
            fixed = self.fixed_team[t]
            if fixed is not None and tuple(members) != fixed:
                raise ValueError(f"Rule II: task {self.tasks[t]} takes exactly its team")
            for r in members:
                if r in seen:
                    raise ValueError(f"Rule I: robot {self.robots[r]} takes tasks "
                                     f"{self.tasks[seen[r]]} and {self.tasks[t]}")
                seen[r] = t
                if not self.eligible[r, t]:
                    raise ValueError(f"Rule III: robot {self.robots[r]} may not take task "
                                     f"{self.tasks[t]} (rate {self.rates[r, t]:.6f}, "
                                     f"threshold {self.threshold})")


def _check_ids(kind: str, ids: Sequence[str]) -> None:
    seen: set[str] = set()
    for i in ids:
        if not isinstance(i, str) or not i:
            raise ValueError(f"{kind} ids must be non-empty strings, not {i!r}")
        if i in seen:
            raise ValueError(f"duplicate {kind} id {i!r}")
        seen.add(i)


def read_rates_csv(text: str) -> tuple[tuple[str, ...], tuple[str, ...], FloatMatrix]:
    """Parse a thesis-style rate table: header `robot,T1,T3,...`, one row per robot.

    A cell is a decimal number in ASCII digits: Python's float() would also read other scripts'
    digits, underscores, 'inf' and 'nan', none of which a rate table means.

    >>> robots, tasks, rates = read_rates_csv("robot,T1,T3\\nR1,0.669572,0.01\\n")
    >>> robots, tasks, rates.tolist()
    (('R1',), ('T1', 'T3'), [[0.669572, 0.01]])
    """
    reader = csv.reader(io.StringIO(text))
    try:
        rows = [row for row in reader if row and any(c.strip() for c in row)]
    except csv.Error as e:
        raise ValueError(f"rate table line {reader.line_num}: not valid CSV: {e}") from None
    if not rows:
        raise ValueError("rate table is empty")
    header = [c.strip() for c in rows[0]]
    if len(header) < 2 or header[0].lower() != "robot":
        raise ValueError("rate table header must be 'robot,TASK,TASK,...'")
    tasks = tuple(header[1:])
    _check_ids("task", tasks)
    robots: list[str] = []
    values: list[list[float]] = []
    for line, row in enumerate(rows[1:], start=2):
        cells = [c.strip() for c in row]
        if len(cells) != len(header):
            raise ValueError(f"rate table line {line}: {len(cells)} cells, header has "
                             f"{len(header)}")
        robots.append(cells[0])
        vals: list[float] = []
        for tid, cell in zip(tasks, cells[1:], strict=True):
            try:
                vals.append(parse_decimal(cell))
            except ValueError:
                raise ValueError(f"rate table line {line}: robot {cells[0]}, task {tid}: "
                                 f"{cell!r} is not a number (ASCII digits)") from None
        values.append(vals)
    _check_ids("robot", robots)
    matrix = np.array(values, dtype=np.float64).reshape(len(robots), len(tasks))
    return tuple(robots), tasks, matrix
