"""LiveRuntime in one process: two sessions over loopback, the loop's guarantees, addressing,
presence, the shared clock, bounded shutdown."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import pytest

from bnmrta.runtime.base import Message, Performative, Runtime
from bnmrta.runtime.live import LiveRuntime, TransportConfig
from bnmrta.runtime.wire import LIVELINESS_TOPIC
from tests.conftest import WALL_CLOCK

from .conftest import free_port

KEY = b"runtime-test-key-0123456789"
pytestmark = [pytest.mark.timeout(60), WALL_CLOCK]


def until(pred: object, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():  # type: ignore[operator]
            return True
        time.sleep(0.01)
    return False


@pytest.fixture
def pair() -> Iterator[tuple[LiveRuntime, LiveRuntime]]:
    port = free_port()
    a = LiveRuntime("rt", "A", KEY, transport=TransportConfig(listen=[f"tcp/127.0.0.1:{port}"]))
    b = LiveRuntime("rt", "B", KEY,
                    transport=TransportConfig(connect=[f"tcp/127.0.0.1:{port}"]))
    try:
        a.start()
        b.start()
        assert until(lambda: a.alive_nodes() == b.alive_nodes() == {"A", "B"})
        yield a, b
    finally:
        t0 = time.monotonic()
        b.close()
        a.close()
        assert time.monotonic() - t0 < 12


def test_is_a_runtime() -> None:
    assert isinstance(LiveRuntime("m", "A", KEY), Runtime)


def test_messages_cross_sessions_and_run_on_the_loop_thread(
    pair: tuple[LiveRuntime, LiveRuntime],
) -> None:
    a, b = pair
    got: list[tuple[str, Message]] = []
    b.subscribe("B/mrta", "cfp", lambda m: got.append((threading.current_thread().name, m)))
    time.sleep(0.2)  # let the subscription reach A
    a.publish(Message(Performative.CFP, "A/mrta", "cfp", {"task": "T1", "pose": (1, 2)},
                      conversation_id="c1"))
    assert until(lambda: len(got) == 1)
    thread, msg = got[0]
    assert thread == "bnmrta-loop-B"
    assert (msg.performative, msg.sender, msg.content) == (
        Performative.CFP, "A/mrta", {"task": "T1", "pose": [1, 2]})
    assert msg.conversation_id == "c1"
    assert msg.msg_id.startswith("m1.A.")
    assert 0 <= msg.sent_at <= b.now()


def test_addressing_by_endpoint_and_node(pair: tuple[LiveRuntime, LiveRuntime]) -> None:
    a, b = pair
    got: list[tuple[str, object]] = []
    b.subscribe("B/mrta", "bid", lambda m: got.append(("B/mrta", m.content["n"])))
    b.subscribe("B/plan", "bid", lambda m: got.append(("B/plan", m.content["n"])))
    a.subscribe("A/mrta", "bid", lambda m: got.append(("A/mrta", m.content["n"])))
    time.sleep(0.2)
    for n, receiver in enumerate([None, "B", "B/plan", "A/mrta", "C"]):
        a.publish(Message(Performative.PROPOSE, "A/x", "bid", {"n": n}, receiver=receiver))
    assert until(lambda: len(got) >= 6)
    time.sleep(0.2)
    assert sorted(got) == [("A/mrta", 0), ("A/mrta", 3), ("B/mrta", 0), ("B/mrta", 1),
                           ("B/plan", 0), ("B/plan", 1), ("B/plan", 2)]
    # Messages to node B travel only to B's key expression: A never declared it.
    assert set(a._zsubs) == {"bnmrta/rt/all/**", "bnmrta/rt/to/A/**"}


def test_unsubscribe_stops_delivery(pair: tuple[LiveRuntime, LiveRuntime]) -> None:
    a, b = pair
    got: list[int] = []
    b.subscribe("B/x", "t", lambda m: got.append(m.content["n"]))
    time.sleep(0.2)
    a.publish(Message(Performative.INFORM, "A/x", "t", {"n": 1}))
    assert until(lambda: got == [1])
    b.unsubscribe("B/x")
    assert b._subs == {}
    a.publish(Message(Performative.INFORM, "A/x", "t", {"n": 2}))
    time.sleep(0.3)
    assert got == [1]


def test_timers_order_cancel_and_never_reenter(pair: tuple[LiveRuntime, LiveRuntime]) -> None:
    a, _ = pair
    order: list[str] = []
    threads: set[str] = set()
    done = threading.Event()

    def mark(name: str) -> None:
        order.append(name)
        threads.add(threading.current_thread().name)

    def kick() -> None:
        a.call_later(0.15, lambda: mark("late"))
        a.call_later(0.05, lambda: mark("early"))
        a.call_later(0.10, lambda: mark("cancelled")).cancel()
        a.subscribe("A/self", "echo", lambda m: mark("echo"))
        a.publish(Message(Performative.INFORM, "A/x", "echo"))
        mark("after-publish")  # publish never runs a handler inside itself
        a.call_later(0.3, done.set)

    t0 = a.now()
    a.call_soon(kick)
    assert done.wait(5)
    assert order == ["after-publish", "echo", "early", "late"]
    assert threads == {"bnmrta-loop-A"}
    assert 0.25 <= a.now() - t0 < 3


def test_a_failing_handler_does_not_stop_the_loop(pair: tuple[LiveRuntime, LiveRuntime]) -> None:
    a, _ = pair

    def boom() -> None:
        raise RuntimeError("agent bug")

    a.call_soon(boom)
    assert a.run_sync(lambda: 41 + 1) == 42
    assert a.handler_errors == 1


def test_presence_replay_then_changes() -> None:
    port = free_port()
    a = LiveRuntime("pres", "A", KEY, transport=TransportConfig(listen=[f"tcp/127.0.0.1:{port}"]))
    b = LiveRuntime("pres", "B", KEY, transport=TransportConfig(connect=[f"tcp/127.0.0.1:{port}"]))
    events: list[tuple[str, bool]] = []
    try:
        a.start()
        a.subscribe("A/watch", LIVELINESS_TOPIC,
                    lambda m: events.append((m.content["node"], m.content["alive"])))
        assert until(lambda: events == [("A", True)])
        b.start()
        assert until(lambda: ("B", True) in events)
        late: list[tuple[str, bool]] = []
        a.subscribe("A/late", LIVELINESS_TOPIC,
                    lambda m: late.append((m.content["node"], m.content["alive"])))
        assert until(lambda: late == [("A", True), ("B", True)])
        b.close()
        assert until(lambda: ("B", False) in events)
        assert events == [("A", True), ("B", True), ("B", False)]
        assert late == [("A", True), ("B", True), ("B", False)]
        assert a.alive_nodes() == {"A"}
        with pytest.raises(ValueError, match="delivered by the runtime"):
            a.publish(Message(Performative.INFORM, "A/x", LIVELINESS_TOPIC))
    finally:
        b.close()
        a.close()


def test_epoch_is_adopted_from_the_running_team() -> None:
    port = free_port()
    epoch = time.time() - 100.0
    a = LiveRuntime("ep", "A", KEY, epoch=epoch,
                    transport=TransportConfig(listen=[f"tcp/127.0.0.1:{port}"]))
    b = LiveRuntime("ep", "B", KEY, transport=TransportConfig(connect=[f"tcp/127.0.0.1:{port}"]))
    lone = LiveRuntime("ep-alone", "C", KEY, epoch_timeout=0.3)
    try:
        a.start()
        b.start()
        lone.start()
        assert b.epoch == epoch
        assert abs(b.now() - a.now()) < 0.05
        assert 100.0 <= b.now() < 110.0
        assert lone.now() < 5.0  # nobody to ask: its own clock starts the mission
    finally:
        for rt in (lone, b, a):
            rt.close()


def test_speed_and_set_clock() -> None:
    rt = LiveRuntime("sp", "A", KEY, epoch=time.time(), speed=10.0).start()
    try:
        fired = threading.Event()
        t_wall = time.monotonic()
        rt.call_later(2.0, fired.set)  # 2 mission seconds = 0.2 s of wall time
        assert fired.wait(3)
        assert 0.15 < time.monotonic() - t_wall < 1.5
        rt.set_clock(time.time() + 1.0)  # mission time 0 is one wall second away
        assert -10.5 < rt.now() < -9.0
        with pytest.raises(ValueError, match="speed"):
            rt.set_clock(time.time(), speed=0.0)
    finally:
        rt.close()


def test_names_must_be_key_expression_chunks() -> None:
    with pytest.raises(ValueError, match="node id"):
        LiveRuntime("m", "R*", KEY)
    with pytest.raises(ValueError, match="mission name"):
        LiveRuntime("a/b", "R1", KEY)
    rt = LiveRuntime("m", "R1", KEY)
    with pytest.raises(ValueError, match="topic"):
        rt.subscribe("R1/x", "bad topic", lambda m: None)
    with pytest.raises(ValueError, match="receiver node"):
        rt.publish(Message(Performative.INFORM, "R1/x", "t", receiver="$*"))


def test_close_is_bounded_idempotent_and_publish_after_close_is_harmless() -> None:
    rt = LiveRuntime("cl", "A", KEY).start()
    t0 = time.monotonic()
    rt.close(timeout=3.0)
    rt.close()
    assert time.monotonic() - t0 < 7
    assert rt.wait(0)
    rt.publish(Message(Performative.INFORM, "A/x", "t"))
    with pytest.raises(TimeoutError):
        rt.run_sync(lambda: 1, timeout=0.1)


def test_transport_defaults_are_loopback_peer_without_multicast() -> None:
    cfg = TransportConfig().to_zenoh()
    assert cfg.get_json("mode") == '"peer"'
    assert cfg.get_json("listen/endpoints") == '["tcp/127.0.0.1:0"]'
    assert cfg.get_json("connect/endpoints") == "[]"
    assert cfg.get_json("scouting/multicast/enabled") == "false"
    client = TransportConfig(mode="client", connect=["tcp/127.0.0.1:7447"]).to_zenoh()
    assert client.get_json("listen/endpoints") == "[]"
    assert client.get_json("transport/link/tx/lease") == "10000"
