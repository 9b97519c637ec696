"""Helpers for the allocation tests: the thesis's task lists and random instances."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import strategies as st

from bnmrta.allocation import SOLVERS, Allocation, AllocationProblem, ga
from bnmrta.allocation.problem import TeamSpec

THESIS_RATES = Path(__file__).resolve().parent.parent / "fixtures" / "thesis_rates"

HIGH, MEDIUM, LOW = 0, 1, 2

#: Table 8.1: (robots required, priority rank).
CH8_TASKS: dict[str, tuple[int, int]] = {
    "T1": (1, HIGH), "T2": (1, MEDIUM), "T3": (1, HIGH),
    "T4": (2, MEDIUM), "T5": (2, LOW), "T6": (1, LOW),
}
#: Table 9.1; Task 7 takes every working camera robot (Table 9.2: Robots 1-3).
CH9_TASKS: dict[str, tuple[int | str, int]] = {
    "T1": (1, HIGH), "T3": (1, HIGH), "T5": (1, HIGH),
    "T2": (1, MEDIUM), "T4": (1, MEDIUM), "T6": (1, MEDIUM),
    "T7": ("all:camera", LOW),
}
CAMERA_ROBOTS = ["R1", "R2", "R3"]
#: Robot 2 failed before Tables 9.6-9.8 were collected (Sec. 9.4).
ROBOT2_FAILED = {"9_6", "9_7", "9_8"}


def table_text(name: str) -> str:
    return (THESIS_RATES / f"table_{name}.csv").read_text()


def thesis_problem(name: str, *, priorities: bool = True) -> AllocationProblem:
    """Printed Table `name` (e.g. "8_13") with its chapter's task list."""
    text = table_text(name)
    tasks = text.splitlines()[0].split(",")[1:]
    teams: dict[str, TeamSpec] = {}
    prios: dict[str, int] = {}
    for t in tasks:
        if name.startswith("8_"):
            k, p = CH8_TASKS[t]
            teams[t] = k
        else:
            spec, p = CH9_TASKS[t]
            if spec == "all:camera":
                failed = {"R2"} if name in ROBOT2_FAILED else set()
                teams[t] = [r for r in CAMERA_ROBOTS if r not in failed]
            else:
                assert isinstance(spec, int)
                teams[t] = spec
        prios[t] = p if priorities else 0
    return AllocationProblem.from_csv_text(text, teams, prios)


#: Rates drawn from a small pool make exact ties (same rate) and coincidental sum ties common.
RATE_POOL = (0.0, 0.03, 0.05, 0.1, 0.2, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.7, 0.8, 0.9)


@st.composite
def random_problems(draw: st.DrawFn, *, max_robots: int = 8, max_tasks: int = 6,
                    single_robot: bool = False) -> AllocationProblem:
    """Random instances with SR, MR and `all:` tasks, three priorities, ties and thresholds."""
    n_r = draw(st.integers(1, max_robots))
    n_t = draw(st.integers(1, max_tasks))
    robots = [f"R{i + 1}" for i in range(n_r)]
    tasks = [f"T{j + 1}" for j in range(n_t)]
    pool = draw(st.lists(st.sampled_from(RATE_POOL), min_size=1, max_size=5, unique=True))
    flat = draw(st.lists(st.sampled_from(pool), min_size=n_r * n_t, max_size=n_r * n_t))
    rates = np.array(flat, dtype=np.float64).reshape(n_r, n_t)
    teams: list[TeamSpec] = []
    for _ in range(n_t):
        if single_robot:
            teams.append(1)
            continue
        kind = draw(st.sampled_from(["sr", "sr", "mr", "all"]))
        if kind == "sr":
            teams.append(1)
        elif kind == "mr":
            teams.append(draw(st.integers(2, 3)))
        else:
            members = draw(st.lists(st.sampled_from(robots), max_size=min(n_r, 4), unique=True))
            teams.append(sorted(members, key=robots.index))
    priorities = draw(st.lists(st.integers(0, 2), min_size=n_t, max_size=n_t))
    threshold = draw(st.sampled_from([0.0, 0.05, 0.3]))
    return AllocationProblem.build(robots, tasks, rates, teams, priorities, threshold=threshold)


def run_solver(name: str, problem: AllocationProblem, seed: int = 1) -> Allocation:
    """A solver from the registry; the GA with a short budget to keep the suite light."""
    if name == "ga":
        return ga.solve(problem, seed=seed, generations=12)
    return SOLVERS[name](problem, seed=seed)
