"""The simulated runtime: event order, timers, the lossy network, determinism."""

from __future__ import annotations

from collections.abc import Callable

from bnmrta.core.domain import NetworkSpec
from bnmrta.mission.monitor import Monitor
from bnmrta.runtime.base import Message, Performative
from bnmrta.runtime.sim import SimRuntime


def _msg(sender: str, topic: str = "t", receiver: str | None = None, **content: object) -> Message:
    return Message(Performative.INFORM, sender, topic, dict(content), receiver)


def test_timers_run_in_time_order_and_ties_in_schedule_order() -> None:
    rt = SimRuntime()
    out: list[tuple[float, str]] = []
    rt.call_later(2.0, lambda: out.append((rt.now(), "b")))
    rt.call_later(1.0, lambda: out.append((rt.now(), "a")))
    rt.call_later(2.0, lambda: out.append((rt.now(), "c")))
    cancelled = rt.call_later(1.5, lambda: out.append((rt.now(), "x")))
    cancelled.cancel()
    assert rt.run() == 2.0
    assert out == [(1.0, "a"), (2.0, "b"), (2.0, "c")]


def test_run_until_stops_the_clock_there() -> None:
    rt = SimRuntime()
    hits: list[float] = []
    rt.call_later(5.0, lambda: hits.append(rt.now()))
    assert rt.run(until=3.0) == 3.0
    assert hits == []
    rt.run()
    assert hits == [5.0]


def test_delivery_by_receiver_endpoint_node_or_everyone() -> None:
    rt = SimRuntime(NetworkSpec(delay=0.01))
    got: dict[str, list[str]] = {"A/x": [], "A/y": [], "B/x": []}
    for ep in got:
        rt.subscribe(ep, "t", lambda m, ep=ep: got[ep].append(str(m.content["n"])))
    rt.publish(_msg("C/z", n=1))
    rt.publish(_msg("C/z", receiver="A", n=2))
    rt.publish(_msg("C/z", receiver="A/y", n=3))
    rt.run()
    assert got == {"A/x": ["1", "2"], "A/y": ["1", "2", "3"], "B/x": ["1"]}
    rt.unsubscribe("A/x")
    rt.publish(_msg("C/z", n=4))
    rt.run()
    assert got["A/x"] == ["1", "2"] and got["B/x"] == ["1", "4"]


def test_network_delay_applies_between_nodes_only() -> None:
    rt = SimRuntime(NetworkSpec(delay=0.25))
    at: list[tuple[str, float]] = []
    rt.subscribe("A/a", "t", lambda m: at.append(("A", rt.now())))
    rt.subscribe("B/b", "t", lambda m: at.append(("B", rt.now())))
    rt.publish(_msg("A/other"))
    rt.run()
    assert at == [("A", 0.0), ("B", 0.25)]


def test_loss_and_duplication_rates_match_the_spec() -> None:
    rt = SimRuntime(NetworkSpec(delay=0.01, jitter=0.02, drop=0.3, duplicate=0.2), seed=7)
    got: list[float] = []
    rt.subscribe("B/b", "t", lambda m: got.append(rt.now() - m.sent_at))
    for _ in range(4000):
        rt.publish(_msg("A/a"))
    rt.run()
    st = rt.stats
    assert st.sent == 4000
    assert abs(st.dropped / 4000 - 0.3) < 0.03
    assert abs(st.duplicated / (4000 - st.dropped) - 0.2) < 0.03
    assert len(got) == 4000 - st.dropped + st.duplicated
    assert min(got) >= 0.01 - 1e-12 and max(got) <= 0.03 + 1e-12


def test_same_seed_same_run_other_seed_other_run() -> None:
    def trace(seed: int) -> list[tuple[float, str]]:
        rt = SimRuntime(NetworkSpec(delay=0.01, jitter=0.05, drop=0.2, duplicate=0.1), seed=seed)
        out: list[tuple[float, str]] = []
        rt.subscribe("B/b", "t", lambda m: out.append((rt.now(), m.msg_id)))
        for i in range(200):
            rt.call_later(i * 0.01, lambda: rt.publish(_msg("A/a")))
        rt.run()
        return out
    assert trace(3) == trace(3)
    assert trace(3) != trace(4)


def test_a_node_that_is_down_neither_sends_nor_receives() -> None:
    rt = SimRuntime()
    got: list[str] = []
    rt.subscribe("B/b", "t", lambda m: got.append(m.sender))
    rt.set_node_down("A")
    rt.publish(_msg("A/a"))
    rt.set_node_down("B")
    rt.publish(_msg("C/c"))
    rt.run()
    assert got == []


def test_messages_round_trip_through_json() -> None:
    m = Message(Performative.CFP, "R1/task_allocation", "mrta/cfp", {"tasks": ["T1"]}, None,
                "P1", "", "m9", 1.5)
    assert Message.from_json(m.to_json()) == m


# --- real time: the paced loop ------------------------------------------------------------


def test_paced_run_waits_for_the_wall_clock_and_keeps_the_event_order() -> None:
    import time

    rt = SimRuntime()
    out: list[tuple[float, str]] = []
    rt.call_later(0.3, lambda: out.append((rt.now(), "b")))
    rt.call_later(0.1, lambda: out.append((rt.now(), "a")))
    rt.call_later(0.3, lambda: out.append((rt.now(), "c")))
    w0 = time.monotonic()
    assert rt.run_paced(speed=2.0) == 0.3
    # 0.3 simulated seconds at 2x take at least 0.15 wall seconds
    assert time.monotonic() - w0 >= 0.15 - 1e-3
    assert out == [(0.1, "a"), (0.3, "b"), (0.3, "c")]


def test_paced_run_stops_at_until_and_on_stop() -> None:
    rt = SimRuntime()
    hits: list[float] = []
    for t in (0.1, 0.2, 5.0):
        rt.call_later(t, lambda: hits.append(rt.now()))
    assert rt.run_paced(speed=100.0, until=1.0) == 1.0 and hits == [0.1, 0.2]
    rt2 = SimRuntime()
    for t in (0.1, 0.2, 0.3):
        rt2.call_later(t, lambda: hits.append(rt2.now()))
    rt2.run_paced(speed=100.0, stop=lambda: len(hits) >= 3)
    assert hits == [0.1, 0.2, 0.1]


def test_call_soon_from_another_thread_runs_at_the_wall_clocks_simulated_time() -> None:
    """A request injected 0.3 wall s into a run at 10x lands at simulated time >= 3 s, before
    the event due at 10 s, on the loop's thread."""
    import threading
    import time

    rt = SimRuntime()
    seen: list[tuple[str, float, str]] = []
    rt.call_later(10.0, lambda: seen.append(("event", rt.now(), threading.current_thread().name)))
    loop = threading.Thread(target=lambda: rt.run_paced(speed=10.0), name="sim-loop")
    loop.start()
    time.sleep(0.3)
    rt.call_soon(lambda: seen.append(("injected", rt.now(), threading.current_thread().name)))
    loop.join(timeout=30)
    assert not loop.is_alive()
    assert [s[0] for s in seen] == ["injected", "event"]
    assert 3.0 - 1e-6 <= seen[0][1] < 10.0 and seen[1][1] == 10.0
    assert {s[2] for s in seen} == {"sim-loop"}


def test_frames_are_called_while_waiting_and_once_at_the_end() -> None:
    rt = SimRuntime()
    frames: list[float] = []
    rt.call_later(1.0, lambda: None)
    rt.run_paced(speed=2.0, on_frame=lambda: frames.append(rt.now()), frame=0.1)
    # 0.5 wall s of waiting at a frame per 0.1 s, then the last one: the clock moves between
    assert len(frames) >= 3 and frames[-1] == 1.0
    assert frames == sorted(frames) and 0.0 < frames[0] < 1.0


def test_a_paced_mission_is_the_unpaced_mission() -> None:
    """Same seed, same events in the same order, same allocations: pacing only waits."""
    import warnings

    from bnmrta.io.mission_file import load_mission
    from bnmrta.mission.simulate import Pace, run_mission
    from tests.conftest import MISSIONS

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = load_mission(MISSIONS / "ch8_distributed.yaml")
        plain = run_mission(m)
        frames: list[int] = []
        monitors = []

        def watch(rt: object, world: object, mon: Monitor) -> Callable[[], None]:
            monitors.append(mon)
            return lambda: frames.append(len(mon.events))
        paced = run_mission(m, pace=Pace(200.0, watch=watch))
    assert paced.allocation_sequence() == plain.allocation_sequence()
    strip = [{k: v for k, v in e.items() if k != "seconds"} for e in plain.events]
    assert [{k: v for k, v in e.items() if k != "seconds"} for e in paced.events] == strip
    assert paced.trajectory == plain.trajectory and paced.end_time == plain.end_time
    # the viewer saw the monitor grow, and everything by the last frame
    assert len(frames) >= 2 and frames == sorted(frames)
    assert frames[-1] == len(monitors[0].events) > 0


def test_local_bus_messages_arrive_as_sent_network_ones_stamped() -> None:
    """A local topic's message reaches its node's agents as the very object sent (nothing
    reads its id or time); a network topic's message, a node's message to itself included,
    carries the runtime's id and time (the exchange agent drops copies by id)."""
    rt = SimRuntime(NetworkSpec(delay=0.1))
    got: list[Message] = []
    rt.subscribe("A/x", "local/hello", got.append)
    rt.subscribe("A/x", "t", got.append)
    rt.subscribe("B/x", "t", got.append)
    local = _msg("A/y", "local/hello", receiver="A")
    rt.call_later(1.0, lambda: rt.publish(local))
    rt.call_later(2.0, lambda: rt.publish(_msg("A/y", "t", receiver="A")))
    rt.call_later(2.0, lambda: rt.publish(_msg("A/y", "t", receiver="A")))
    rt.call_later(3.0, lambda: rt.publish(_msg("A/y", "t")))
    rt.run()
    assert got[0] is local and got[0].msg_id == "" and got[0].sent_at == 0.0
    ids = [m.msg_id for m in got[1:]]
    assert [m.sent_at for m in got[1:]] == [2.0, 2.0, 3.0, 3.0]
    assert ids[2] == ids[3] and len(set(ids)) == 3 and "" not in ids
    assert rt.stats.local == 4 and rt.stats.sent == 1 and rt.stats.delivered == 5


def test_run_drops_cancelled_entries_and_ends_at_until_or_at_max_events() -> None:
    rt = SimRuntime()
    hits: list[float] = []
    for t in (1.0, 2.0, 3.0):
        rt.call_later(t, lambda: hits.append(rt.now()))
    late = rt.call_later(4.0, lambda: hits.append(rt.now()))
    late.cancel()
    assert rt.run(max_events=2) == 2.0 and hits == [1.0, 2.0]
    assert rt.run(until=10.0) == 10.0 and hits == [1.0, 2.0, 3.0]
    assert rt.queued == 0 and rt.events_run == 3
    rt.call_later(1.0, lambda: hits.append(rt.now())).cancel()
    assert rt.run(until=12.0) == 12.0 and hits == [1.0, 2.0, 3.0]


def _random_schedule(seed: int) -> tuple[list[int], list[int], SimRuntime]:
    """300 timers at a few distinct times (so that many tie), callbacks that schedule more
    (some at once), a tenth cancelled, the run cut by `max_events` and `until` in between:
    what ran, and what a heap of every (time, sequence number) pair would have run."""
    import heapq
    import random

    rng = random.Random(seed)
    rt = SimRuntime()
    ran: list[int] = []
    ref: list[tuple[float, int]] = []
    cancelled: set[int] = set()
    seq = [0]

    def schedule(delay: float) -> None:
        seq[0] += 1
        me = seq[0]
        heapq.heappush(ref, (rt.now() + max(0.0, delay), me))

        def cb() -> None:
            ran.append(me)
            if rng.random() < 0.3:
                schedule(rng.choice((0.0, 0.0, 0.5, 1.0)))
        timer = rt.call_later(delay, cb)
        if rng.random() < 0.1:
            timer.cancel()
            cancelled.add(me)

    for _ in range(300):
        schedule(rng.choice((0.0, 0.25, 0.5, 1.0, 1.0, 2.0, 3.5)))
    rt.run(max_events=50)
    assert rt.run(until=1.0) == 1.0
    rt.run()
    return ran, [me for _, me in sorted(ref) if me not in cancelled], rt


def test_the_queue_runs_events_in_the_order_a_heap_of_time_and_sequence_would() -> None:
    for seed in range(40):
        ran, expected, rt = _random_schedule(seed)
        assert ran == expected, seed
        assert rt.queued == 0 and rt.pending() == 0


def test_queued_counts_cancelled_entries_until_they_are_popped() -> None:
    rt = SimRuntime()
    a = rt.call_later(1.0, lambda: None)
    rt.call_later(1.0, lambda: None)
    rt.call_later(2.0, lambda: None)
    a.cancel()
    assert (rt.queued, rt.pending()) == (3, 2)
    assert rt.run(until=1.5) == 1.5 and (rt.queued, rt.pending(), rt.events_run) == (1, 1, 1)


def test_close_drops_pending_events_and_subscriptions() -> None:
    rt = SimRuntime()
    got: list[str] = []
    rt.subscribe("A/a", "t", lambda m: got.append(str(m.content["n"])))
    rt.call_later(1.0, lambda: got.append("timer"))
    rt.publish(_msg("B/b", n=1))
    assert rt.queued == 2
    rt.close()
    assert rt.queued == 0 and rt.pending() == 0
    rt.publish(_msg("B/b", n=2))          # nobody listens any more
    assert rt.run(until=2.0) == 2.0
    assert got == [] and rt.queued == 0
