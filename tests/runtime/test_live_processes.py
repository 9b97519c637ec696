"""Real processes over zenoh on loopback: signed rounds, kill -9 detection, a rogue, a replay.

The test process is itself a team member (an observer / auctioneer with a LiveRuntime); the
children are `node.py` processes. Every child is killed by the `spawn` fixture, and every test
is bounded by pytest-timeout.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from functools import partial
from typing import Any

import pytest

from bnmrta.runtime.base import Message, Performative
from bnmrta.runtime.live import LiveRuntime, TransportConfig
from bnmrta.runtime.wire import LIVELINESS_TOPIC
from tests.conftest import WALL_CLOCK

from .conftest import TEAM_KEY, Child, Spawner, free_port

pytestmark = [pytest.mark.timeout(60), WALL_CLOCK]
MISSION = "proc"


class Observer:
    """The test's own team member: records messages and presence changes."""

    def __init__(self, rt: LiveRuntime) -> None:
        self.rt = rt
        self.msgs: list[Message] = []
        self.presence: list[tuple[str, bool, float]] = []
        for topic in ("cfp", "bid", "award"):
            rt.subscribe("obs/mrta", topic, self.msgs.append)
        rt.subscribe("obs/watch", LIVELINESS_TOPIC, lambda m: self.presence.append(
            (m.content["node"], m.content["alive"], time.monotonic())))

    def wait(self, pred: object, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.rt.run_sync(pred):  # type: ignore[arg-type]
                return
            time.sleep(0.02)
        raise AssertionError(f"timed out waiting for {what}; msgs {self.msgs[-5:]}, "
                             f"presence {self.presence}")


@pytest.fixture
def hub() -> Iterator[tuple[Observer, str]]:
    """The observer, listening on a free loopback port the children connect to."""
    port = free_port()
    rt = LiveRuntime(MISSION, "obs", TEAM_KEY.encode(),
                     transport=TransportConfig(listen=[f"tcp/127.0.0.1:{port}"]))
    obs = Observer(rt)
    rt.start()
    try:
        yield obs, f"tcp/127.0.0.1:{port}"
    finally:
        rt.close()


def _appeared(node: str, e: dict[str, Any]) -> bool:
    return e["ev"] == "presence" and e["node"] == node and bool(e["alive"])


def member(spawn: Spawner, endpoint: str, node: str, bid: float = 0.5, **kw: str) -> Child:
    args = ["member", "--mission", MISSION, "--node", node, "--connect", endpoint,
            "--bid", str(bid), "--lifetime", "50"]
    for k, v in kw.items():
        args += [f"--{k}", v]
    return spawn.start(*args)


def test_signed_cfp_propose_accept_round_between_processes(
    spawn: Spawner, hub: tuple[Observer, str]
) -> None:
    obs, endpoint = hub
    kids = {n: member(spawn, endpoint, n, bid) for n, bid in (("A", 0.25), ("B", 0.75))}
    for c in kids.values():
        c.expect(lambda e: e["ev"] == "ready", 20, "ready")
    obs.wait(lambda: obs.rt.alive_nodes() >= {"A", "B", "obs"}, 10, "members alive")
    for c in kids.values():  # members see each other too (the mesh formed by gossip)
        for n in ("A", "B", "obs"):
            c.expect(partial(_appeared, n), 10, f"presence of {n}")
    time.sleep(0.3)  # subscriptions propagate

    obs.rt.publish(Message(Performative.CFP, "obs/mrta", "cfp", {"task": "T1"},
                           conversation_id="round-1"))
    obs.wait(lambda: sum(m.performative is Performative.PROPOSE for m in obs.msgs) == 2,
             10, "two bids")
    bids = {m.sender: m.content["bid"] for m in obs.msgs if m.performative is Performative.PROPOSE}
    assert bids == {"A/mrta": 0.25, "B/mrta": 0.75}
    assert all(m.receiver == "obs/mrta" and m.conversation_id == "round-1"
               for m in obs.msgs if m.performative is Performative.PROPOSE)
    winner = max(bids, key=lambda s: bids[s])
    obs.rt.publish(Message(Performative.ACCEPT, "obs/mrta", "award",
                           {"task": "T1", "winner": winner}, conversation_id="round-1"))
    kids["B"].expect(lambda e: e["ev"] == "awarded" and e["task"] == "T1", 10, "award at B")
    kids["A"].expect(lambda e: e["ev"] == "msg" and e["topic"] == "award", 10, "award at A")
    # A bid is addressed to the auctioneer: the other member never receives it.
    assert not any(e["ev"] == "msg" and e["topic"] == "bid" for e in kids["A"].drain())
    assert all(e.get("thread", "bnmrta-loop-A") == "bnmrta-loop-A" for e in kids["A"].seen)
    assert obs.rt.verifier.rejected == {}


def test_kill9_is_detected_by_liveliness_and_a_restart_rejoins(
    spawn: Spawner, hub: tuple[Observer, str]
) -> None:
    obs, endpoint = hub
    a = member(spawn, endpoint, "A")
    b = member(spawn, endpoint, "B")
    first = a.expect(lambda e: e["ev"] == "ready", 20, "ready")
    b.expect(lambda e: e["ev"] == "ready", 20, "ready")
    obs.wait(lambda: obs.rt.alive_nodes() >= {"A", "B"}, 10, "members alive")
    b.expect(lambda e: e["ev"] == "presence" and e["node"] == "A" and e["alive"], 10, "A at B")

    killed = time.monotonic()
    a.kill9()
    obs.wait(lambda: ("A", False) in [(n, al) for n, al, _ in obs.presence], 8, "A gone")
    gone_at = next(t for n, al, t in obs.presence if n == "A" and not al)
    assert gone_at - killed < 5.0  # the TCP link closes at once; the 3 s lease is the bound
    assert "A" not in obs.rt.alive_nodes()
    b.expect(lambda e: e["ev"] == "presence" and e["node"] == "A" and not e["alive"], 8,
             "A gone at B")

    again = member(spawn, endpoint, "A")
    second = again.expect(lambda e: e["ev"] == "ready", 20, "ready")
    assert second["boot"] != first["boot"]
    assert second["epoch"] == first["epoch"] == obs.rt.epoch  # same mission clock
    obs.wait(lambda: "A" in obs.rt.alive_nodes(), 10, "A back")
    b.expect(lambda e: e["ev"] == "presence" and e["node"] == "A" and e["alive"]
             and e is not b.seen[0], 10, "A back at B")
    assert [al for n, al, _ in obs.presence if n == "A"] == [True, False, True]


def test_a_process_without_the_key_is_ignored_and_logged(
    spawn: Spawner, hub: tuple[Observer, str]
) -> None:
    obs, endpoint = hub
    a = member(spawn, endpoint, "A")
    a.expect(lambda e: e["ev"] == "ready", 20, "ready")
    obs.wait(lambda: "A" in obs.rt.alive_nodes(), 10, "A alive")
    rogue = spawn.start("rogue", "--mission", MISSION, "--node", "rogue", "--connect", endpoint,
                        "--count", "5", "--lifetime", "30", key=None)
    rogue.expect(lambda e: e["ev"] == "done", 20, "rogue done")
    time.sleep(0.5)

    # Neither the member nor the observer let a single rogue message through...
    assert not [e for e in a.drain() if e["ev"] in ("msg", "awarded")]
    assert obs.rt.run_sync(lambda: list(obs.msgs)) == []
    # ...nor the fake team member it announced.
    assert "R9" not in obs.rt.alive_nodes() and "rogue" not in obs.rt.alive_nodes()
    # Each kind of rejection is logged, one line naming the claimed sender and the reason.
    for reason in ("bad signature", "unsigned"):
        line = a.wait_stderr(f": {reason}", 5)
        assert "rejected message from 'rogue" in line
    assert "bad liveliness token" in a.wait_stderr("bad liveliness token", 5)
    counts = obs.rt.verifier.rejected
    assert counts["bad signature"] >= 5 and counts["unsigned"] >= 5, counts
    assert counts["bad liveliness token"] >= 2, counts
    a.terminate()
    final = a.expect(lambda e: e["ev"] == "rejected", 10, "final counts")
    assert final["counts"]["bad signature"] >= 5 and final["counts"]["unsigned"] >= 5


def test_a_replayed_or_tampered_award_is_rejected(
    spawn: Spawner, hub: tuple[Observer, str]
) -> None:
    obs, endpoint = hub
    a = member(spawn, endpoint, "A")
    a.expect(lambda e: e["ev"] == "ready", 20, "ready")
    eve = spawn.start("replayer", "--mission", MISSION, "--node", "eve", "--connect", endpoint,
                      "--count", "3", "--lifetime", "30", key=None)
    eve.expect(lambda e: e["ev"] == "ready", 20, "ready")
    obs.wait(lambda: "A" in obs.rt.alive_nodes(), 10, "A alive")
    time.sleep(0.5)  # eve's and A's subscriptions reach the observer

    obs.rt.publish(Message(Performative.ACCEPT, "obs/mrta", "award",
                           {"task": "T1", "winner": "A/mrta"}))
    a.expect(lambda e: e["ev"] == "awarded", 10, "the genuine award")
    eve.expect(lambda e: e["ev"] == "captured", 10, "capture")
    done = eve.expect(lambda e: e["ev"] == "done", 10, "replays sent")
    assert done["tampered"]
    a.wait_stderr("replayed", 5)
    a.wait_stderr("bad signature", 5)
    time.sleep(0.3)
    awards = [e for e in a.drain() if e["ev"] == "awarded"]
    assert len(awards) == 1  # the award was acted on once, despite 3 replays
    # The observer also hears the replays of its own award: all refused, none delivered.
    assert obs.rt.verifier.rejected == {"replayed": 3, "bad signature": 3}
    assert [m.content for m in obs.msgs] == [{"task": "T1", "winner": "A/mrta"}]
