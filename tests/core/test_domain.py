"""Mission-wide rules of `bnmrta.core.domain` that a model validator enforces on any mission,
from a file or built in code."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from bnmrta.core.domain import Mission, Robot, Task

R1 = Robot(id="R1", skills=("driving",), battery=3.3, position=(0, 0))


def task(tid: str, release: str | list[str] = "start") -> Task:
    return Task(id=tid, skills=("driving",), target=(3, 4), release=release)


@pytest.mark.parametrize(("tasks", "message"), [
    ([task("T0"), task("T1", "completed:T2"), task("T2", "completed:T1")],
     "T1 -> T2 -> T1 can never be released"),
    ([task("T1", "found:T1")], "T1 -> T1 can never be released"),
    ([task("T0"), task("T1", ["t=3", "released:T3"]), task("T2", "completed:T1"),
      task("T3", "found:T2")], "T1 -> T3 -> T2 -> T1 can never be released"),
])
def test_a_release_cycle_is_refused(tasks: list[Task], message: str) -> None:
    with pytest.raises(ValidationError, match=message):
        Mission(robots=[R1], tasks=tasks)


def test_shared_and_chained_dependencies_are_not_cycles() -> None:
    # a diamond (T3 waits on T1 and T2, both on T0) and a long chain are fine
    chain = [task("C0")] + [task(f"C{i}", f"completed:C{i - 1}") for i in range(1, 2000)]
    m = Mission(robots=[R1], tasks=[task("T0"), task("T1", "found:T0"), task("T2", "completed:T0"),
                                    task("T3", ["completed:T1", "released:T2"]), *chain])
    assert len(m.tasks) == 2004
