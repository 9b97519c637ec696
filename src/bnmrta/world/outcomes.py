"""What really happened in an attempt, told from the world's log.

A robot's attempt record says what it knew when it set off and whether it thinks it succeeded;
the world knows why it failed. `attempt_accounts` reads the world's events of that robot while
the attempt lasted and gives the true conditions of the task's skills at its start (uncertain
world), the mechanisms that acted (failed uses per skill; stalls, brown-outs and failures,
obstacles, looks, drops, refusals) and the `cause`: the mechanism that failed it, if any. A
look that missed a target that was there fails the attempt in the world's eyes (`success`
False, cause ``missed detection``) even though the robot, which cannot tell a miss from an
empty place, records a completed look.
"""

from __future__ import annotations

import bisect
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from bnmrta.world.sim import WorldEvent

#: The world events that tell how an attempt went.
MECHANISMS = frozenset({"skill_malfunction", "robot_failure", "blocked", "target_not_found",
                        "target_found", "target_dropped", "refused", "skill_degradation",
                        "truth_outcome"})


def _cause(e: WorldEvent) -> str | None:
    """The mechanism an event stands for when it ends an attempt, else None."""
    if e.kind == "robot_failure":
        return str(e.data.get("reason", "fault"))
    if e.kind == "skill_malfunction":
        return f"use:{e.data.get('skill')}"
    if e.kind == "blocked":
        return "obstacle"
    if e.kind == "refused":
        return str(e.data.get("reason", "refused"))
    if e.kind == "target_dropped":
        return "target dropped"
    if e.kind == "truth_outcome" and not e.data.get("h", True):
        return f"truth:{e.data.get('cause')}"
    return None


def conditions_at(events: Iterable[WorldEvent], t: float) -> dict[str, str]:
    """A robot's hidden skill conditions ("good"/"bad") at time `t`, from its events in time
    order: those drawn at the start, changed by the degradations up to `t` (empty in the
    nominal world)."""
    out: dict[str, str] = {}
    for e in events:
        if e.t > t:
            break
        if e.kind == "hidden_conditions":
            out.update({str(s): str(c) for s, c in e.data["conditions"].items()})
        elif e.kind == "skill_degradation" and "state" in e.data:
            out[str(e.data["skill"])] = str(e.data["state"])
    return out


def attempt_accounts(events: Sequence[WorldEvent], attempts: Sequence[Mapping[str, Any]],
                     skills: Mapping[str, Sequence[str]]) -> list[dict[str, Any]]:
    """What the world saw of each attempt (`robot`, `task`, `started`, `ended`, `success`);
    `events` are the world's, in time order, `skills` the skills each task needs."""
    by_robot: dict[str, list[WorldEvent]] = {}
    for e in events:
        if e.robot is not None and (e.kind in MECHANISMS or e.kind == "hidden_conditions"):
            by_robot.setdefault(e.robot, []).append(e)
    times = {rid: [e.t for e in evs] for rid, evs in by_robot.items()}
    out = []
    for a in attempts:
        rid = str(a["robot"])
        evs = by_robot.get(rid, [])
        t0, t1 = float(a["started"]), float(a["ended"])
        lo = bisect.bisect_left(times.get(rid, []), t0 - 1e-9)
        hi = bisect.bisect_right(times.get(rid, []), t1 + 1e-9)
        out.append(_account(evs[lo:hi], conditions_at(evs, t0), bool(a["success"]),
                            skills.get(str(a["task"]), ())))
    return out


def _account(seen: Sequence[WorldEvent], cond: Mapping[str, str], success: bool,
             skills: Sequence[str]) -> dict[str, Any]:
    seen = [e for e in seen if e.kind in MECHANISMS]
    cause: str | None = None
    if not success:
        causes = [c for e in seen if (c := _cause(e)) is not None]
        cause = causes[-1] if causes else "unknown"
    else:
        missed = [e for e in seen if e.kind == "target_not_found"
                  and e.data.get("reason") in ("missed", "camera malfunction")]
        if missed:
            success = False
            cause = ("missed detection" if missed[-1].data["reason"] == "missed"
                     else "use:camera")
    failed_uses: dict[str, int] = {}
    for e in seen:
        if e.kind == "skill_malfunction":
            skill = str(e.data.get("skill"))
            failed_uses[skill] = failed_uses.get(skill, 0) + 1
    return {"success": success, "cause": cause,
            "conditions": {s: cond[s] for s in skills if s in cond},
            "failed_uses": failed_uses,
            "events": [{"t": e.t, "kind": e.kind, **dict(e.data)} for e in seen
                       if e.kind != "skill_malfunction"]}
