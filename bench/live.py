"""Live runtime benchmark: MRTA round latency with N robot processes on loopback.

    python bench/live.py                       # 6, 20, 50 robot processes, peer mesh
    python bench/live.py --sizes 6 --rounds 50
    python bench/live.py --topology router     # clients through one zenoh router instead
    python bench/live.py --agents --repeat 3   # the real agents, three missions per size
    python bench/live.py --agents --topology router

A round is the auction's message pattern: the auctioneer (this process) publishes a CFP, every
robot process answers a PROPOSE addressed to it, it publishes the ACCEPT, and every robot acks.
Reported: the round latency, from the CFP until the last robot has received the award (each
robot stamps `time.time()` on receipt; the processes share one machine, so one clock), and the
time until every bid is in. The same bidder loop then runs on the simulated runtime
(`bnmrta.runtime.sim`, its default network: 5 ms per hop) with the same team, for comparison:
simulated latency (what the simulation assumes) and the wall time a simulated round costs.
This is the transport with a minimal bidder. Before the rounds, the idle team's CPU is
measured for `--idle` seconds (the robot processes' user + system time from /proc): what the
topology itself costs, keep-alives and all.

With `--agents`, the real agents instead: a generated centralized mission with N robots (half
with a camera, half with an arm, on a grid) and N/2 tasks in two waves, run by
`bnmrta.mission.team.start_team` (the world and N robot processes, at speed 1) and by
`bnmrta.mission.run_mission` on the simulated runtime. Per MRTA process, from the
mission timeline: the announcement until the allocation (every bid in, or the bid timeout, and
the exact solver); until every robot has the award (the last robot's first `award_received`
observation in its KB, which its exchange agent files on receipt: the round latency proper);
and until the process closed (every robot acknowledged the award, then the new holders the
execute order). `--topology router` launches the team through a router process
(`bnmrta router`, every process a client); `--repeat K` runs K generated missions (seeds 1..K)
per size and pools their processes.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from bnmrta.runtime.base import Message, Performative, Runtime
from bnmrta.runtime.live import LiveRuntime, TransportConfig
from bnmrta.runtime.wire import KEY_ENV, generate_team_key, load_team_key

MISSION = "bench"
AUC = "auc"


class Bidder:
    """Answers every CFP with a bid and acks every award, stamping when it got it."""

    def __init__(self, rt: Runtime, node: str, clock: Callable[[], float]) -> None:
        self.rt, self.me, self.clock = rt, f"{node}/mrta", clock
        self.bid = (sum(map(ord, node)) % 97) / 100
        rt.subscribe(self.me, "cfp", self.on_cfp)
        rt.subscribe(self.me, "award", self.on_award)

    def on_cfp(self, msg: Message) -> None:
        self.rt.publish(Message(Performative.PROPOSE, self.me, "bid",
                                {"round": msg.content["round"], "bid": self.bid},
                                receiver=msg.sender))

    def on_award(self, msg: Message) -> None:
        got = self.clock()
        self.rt.publish(Message(Performative.INFORM, self.me, "ack",
                                {"round": msg.content["round"], "got": got},
                                receiver=msg.sender))


@dataclass
class Round:
    start: float
    bids: dict[str, float] = field(default_factory=dict)
    acks: dict[str, float] = field(default_factory=dict)
    bids_in: float | None = None
    complete: bool = False


class Auctioneer:
    """Runs `rounds` rounds one after the other; a round that stalls times out after 5 s."""

    def __init__(self, rt: Runtime, n: int, rounds: int, clock: Callable[[], float],
                 gap: float = 0.02, timeout: float = 5.0) -> None:
        self.rt, self.n, self.rounds, self.clock = rt, n, rounds, clock
        self.gap, self.timeout = gap, timeout
        self.me = f"{AUC}/mrta"
        self.done = threading.Event()
        self.results: list[Round] = []
        self._timer: Any = None
        rt.subscribe(self.me, "bid", self.on_bid)
        rt.subscribe(self.me, "ack", self.on_ack)

    def begin(self) -> None:
        self._next()

    def _next(self) -> None:
        if len(self.results) >= self.rounds:
            self.done.set()
            return
        r = len(self.results)
        self.results.append(Round(start=self.clock()))
        self.rt.publish(Message(Performative.CFP, self.me, "cfp", {"round": r, "task": "T"}))
        self._timer = self.rt.call_later(self.timeout, lambda: self._finish(r))

    def _finish(self, r: int) -> None:
        if r == len(self.results) - 1:
            if self._timer is not None:
                self._timer.cancel()
            self.rt.call_later(self.gap, self._next)

    def on_bid(self, msg: Message) -> None:
        r = msg.content["round"]
        cur = self.results[r]
        cur.bids[msg.sender] = msg.content["bid"]
        if len(cur.bids) == self.n and cur.bids_in is None:
            cur.bids_in = self.clock() - cur.start
            winner = max(sorted(cur.bids), key=lambda s: cur.bids[s])
            self.rt.publish(Message(Performative.ACCEPT, self.me, "award",
                                    {"round": r, "winner": winner}))

    def on_ack(self, msg: Message) -> None:
        r = msg.content["round"]
        cur = self.results[r]
        cur.acks[msg.sender] = msg.content["got"]
        if len(cur.acks) == self.n and not cur.complete:
            cur.complete = True
            self._finish(r)

    def latencies(self, warmup: int) -> tuple[list[float], list[float], int]:
        """(round latencies, bids-in times) in ms of the complete rounds after warm-up."""
        lat, bids, lost = [], [], 0
        for res in self.results[warmup:]:
            if not res.complete or res.bids_in is None:
                lost += 1
                continue
            lat.append((max(res.acks.values()) - res.start) * 1000)
            bids.append(res.bids_in * 1000)
        return lat, bids, lost


# --- child process ----------------------------------------------------------------------------


def run_bidder(node: str, connect: str, mode: str, lifetime: float) -> None:
    rt = LiveRuntime(MISSION, node, load_team_key(), epoch=0.0, transport=TransportConfig(
        connect=[connect], mode="client" if mode == "router" else "peer"))
    Bidder(rt, node, time.time)
    rt.start()
    signal.signal(signal.SIGTERM, lambda *_: rt.stop())
    rt.wait(lifetime)
    rt.close(timeout=2.0)
    os._exit(0)


# --- driver -----------------------------------------------------------------------------------


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, round(q * (len(xs) - 1)))] if xs else float("nan")


def process_cpu(pids: list[int]) -> float:
    """CPU seconds (user + system) the processes used so far (Linux /proc)."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    for pid in pids:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rpartition(")")[2].split()
        total += (int(fields[11]) + int(fields[12])) / tick
    return total


def live_rounds(n: int, rounds: int, warmup: int, topology: str,
                idle: float = 5.0) -> dict[str, Any]:
    """Start n bidder processes and the auctioneer here; run the rounds; kill everything."""
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    key = generate_team_key()
    env = dict(os.environ, **{KEY_ENV: key})
    router = None
    if topology == "router":
        import zenoh

        cfg = TransportConfig(listen=[ep], mode="peer").to_zenoh()
        cfg.insert_json5("mode", '"router"')
        router = zenoh.open(cfg)
        auc_transport = TransportConfig(connect=[ep], mode="client")
    else:
        auc_transport = TransportConfig(listen=[ep])
    rt = LiveRuntime(MISSION, AUC, key.encode(), epoch=0.0, transport=auc_transport)
    auc = Auctioneer(rt, n, rounds + warmup, time.time)
    procs: list[subprocess.Popen[bytes]] = []
    t0 = time.monotonic()
    try:
        rt.start()
        for i in range(n):
            procs.append(subprocess.Popen(
                [sys.executable, __file__, "--bidder", f"R{i + 1}", "--connect", ep,
                 "--topology", topology], env=env, stdin=subprocess.DEVNULL,
                start_new_session=True))
        deadline = time.monotonic() + 60 + 2 * n
        while len(rt.alive_nodes()) < n + 1:
            if time.monotonic() > deadline:
                raise TimeoutError(f"only {len(rt.alive_nodes()) - 1} of {n} robots joined")
            time.sleep(0.05)
        joined = time.monotonic() - t0
        time.sleep(1.0 + n / 20)  # subscriptions and the gossip mesh settle
        idle_cores = None
        if idle > 0 and os.path.exists(f"/proc/{procs[0].pid}/stat"):
            # what the team costs doing nothing: keep-alives, liveliness, the event loops
            pids = [p.pid for p in procs]
            c0, w0 = process_cpu(pids), time.monotonic()
            time.sleep(idle)
            idle_cores = (process_cpu(pids) - c0) / (time.monotonic() - w0)
        rt.call_soon(auc.begin)
        if not auc.done.wait(30 + (rounds + warmup) * 2.0):
            raise TimeoutError("rounds did not finish")
        lat, bids, lost = rt.run_sync(lambda: auc.latencies(warmup))
        peers = rt.peers()
    finally:
        for p in procs:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
        for p in procs:
            p.wait(timeout=10)
        rt.close()
        if router is not None:
            router.close()  # type: ignore[no-untyped-call]
    return {"n": n, "joined_s": joined, "lat": lat, "bids": bids, "lost": lost, "peers": peers,
            "idle_cores": idle_cores}


def sim_rounds(n: int, rounds: int, warmup: int) -> dict[str, Any]:
    """The same team and loop on the simulated runtime."""
    from bnmrta.runtime.sim import SimRuntime

    rt = SimRuntime()
    for i in range(n):
        Bidder(rt, f"R{i + 1}", rt.now)
    auc = Auctioneer(rt, n, rounds + warmup, rt.now)
    rt.call_later(0.0, auc.begin)
    w0 = time.perf_counter()
    rt.run(stop=auc.done.is_set, until=1e6)
    wall = (time.perf_counter() - w0) / (rounds + warmup) * 1000
    lat, bids, lost = auc.latencies(warmup)
    return {"n": n, "lat": lat, "bids": bids, "lost": lost, "wall_ms_per_round": wall}


def agents_mission(n: int, seed: int = 1) -> dict[str, Any]:
    """A centralized mission document: n robots on a grid, n // 2 tasks in two waves."""
    import random

    rng = random.Random(seed)
    side = max(2, int(n ** 0.5 + 0.999))
    robots = []
    for i in range(n):
        skills = ["driving", "camera"] if i % 2 == 0 else ["driving", "arm"]
        robots.append({"id": f"R{i + 1}", "type": "ST", "skills": skills,
                       "battery": round(rng.uniform(3.0, 3.3), 2), "speed": 2.0,
                       "position": [float(10 * (i % side)), float(10 * (i // side))]})
    tasks = []
    for j in range(max(2, n // 2)):
        skill = "camera" if j % 2 == 0 else "arm"
        x, y = rng.uniform(-5, 10 * side), rng.uniform(-5, 10 * side)
        tasks.append({"id": f"T{j + 1}", "robots": 1, "skills": ["driving", skill],
                      "target": [round(x, 1), round(y, 1)],
                      "priority": ["high", "medium", "low"][j % 3],
                      "release": "start" if j < n // 4 or j < 1 else "t=6"})
    lo, hi = -20.0, 10.0 * side + 20.0
    return {"name": f"bench-agents-{n}", "threshold": 0.05, "cpts": "expert",
            "map": {"bounds": [[lo, lo], [hi, hi]]},
            "system": {"kind": "centralized", "controller": "R1"},
            "robots": robots, "tasks": tasks, "world": {"time_limit": 240.0}}


def _round_latencies(events: list[dict[str, Any]]) -> tuple[list[float], list[float]]:
    """(announcement -> allocation, announcement -> process closed) per process, in ms."""
    ann = {e["process"]: float(e["t"]) for e in events if e["kind"] == "announcement"}
    alloc, closed = [], []
    for e in events:
        if e.get("process") in ann:
            dt = (float(e["t"]) - ann[e["process"]]) * 1000
            if e["kind"] == "allocation":
                alloc.append(dt)
            elif e["kind"] == "process_closed":
                closed.append(dt)
    return alloc, closed


def first_receipts(kb_dir: Any, robots: list[str]) -> dict[str, dict[str, float]]:
    """process -> robot -> its first receipt of the award (mission seconds), from the
    `award_received` observations every robot's exchange agent files in its KB."""
    import sqlite3

    first: dict[str, dict[str, float]] = {}
    for rid in robots:
        db = sqlite3.connect(f"file:{kb_dir / f'{rid}.sqlite'}?mode=ro", uri=True)
        try:
            rows = db.execute("SELECT t, data FROM observations "
                              "WHERE kind = 'award_received'").fetchall()
        finally:
            db.close()
        for t, data in rows:
            got = first.setdefault(json.loads(data)["process"], {})
            got[rid] = min(float(t), got.get(rid, float("inf")))
    return first


def _award_latencies(events: list[dict[str, Any]], kb_dir: Any,
                     robots: list[str]) -> tuple[list[float], list[int]]:
    """Per process, announcement -> the last robot's first receipt of the award, in ms, and
    how many robots received it."""
    ann = {e["process"]: float(e["t"]) for e in events if e["kind"] == "announcement"}
    first = first_receipts(kb_dir, robots)
    last, count = [], []
    for pid, t0 in ann.items():
        if pid in first:
            last.append((max(first[pid].values()) - t0) * 1000)
            count.append(len(first[pid]))
    return last, count


def agents_rounds(n: int, timeout: float, topology: str = "mesh", seed: int = 1) -> dict[str, Any]:
    """The generated mission live (n robot processes + the world) and simulated."""
    import tempfile
    import warnings
    from pathlib import Path

    from bnmrta.io.mission_file import mission_from_document
    from bnmrta.mission import run_mission
    from bnmrta.mission.team import start_team

    doc = agents_mission(n, seed)
    mission = mission_from_document(doc, "bench")
    robots = [r.id for r in mission.robots]
    with tempfile.TemporaryDirectory(prefix="bnmrta-bench-") as tmp:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sim = run_mission(mission, kb_dir=Path(tmp) / "sim-kb")
        s_alloc, s_closed = _round_latencies(sim.events)
        s_award, _ = _award_latencies(sim.events, Path(tmp) / "sim-kb", robots)
        path = Path(tmp) / "mission.json"
        path.write_text(json.dumps(doc))
        report = Path(tmp) / "report"
        t0 = time.monotonic()
        team = start_team(path, report, speed=1.0, timeout=timeout,
                          world_log=Path(tmp) / "world.log", start_timeout=120.0,
                          topology=topology)
        try:
            code = team.world.wait(timeout=timeout + 180)
        finally:
            team.close()
        wall = time.monotonic() - t0
        if not (report / "live.json").exists():
            tail = (Path(tmp) / "world.log").read_text(errors="replace")[-3000:]
            raise RuntimeError(f"the world wrote no report (exit {code}); its log ends:\n{tail}")
        live = json.loads((report / "live.json").read_text())
        events = json.loads((report / "timeline.json").read_text())
        award, received = _award_latencies(events, report / "kb", robots)
    alloc, closed = _round_latencies(events)
    return {"n": n, "code": code, "verdict": live["verdict"], "wall_s": wall,
            "load": os.getloadavg(), "alloc": alloc, "award": award, "received": received,
            "closed": closed, "sim_alloc": s_alloc, "sim_award": s_award, "sim_closed": s_closed,
            "sim_verdict": sim.verdict, "same": live["allocation_sequence"] == [
                {t: list(rs) for t, rs in step.items()} for step in sim.allocation_sequence()]}


def agents_main(sizes: list[int], timeout: float, out: list[dict[str, Any]],
                topology: str = "mesh", repeat: int = 1) -> None:
    print(f"real agents, centralized, speed 1, topology {topology}, {repeat} mission(s) per size")
    print("| robots | missions | MRTA processes | to allocation (median / max) "
          "| every robot has the award (median / p90 / max) | robots reached "
          "| to closed (median / max) | sim: allocation / award / closed | verdicts "
          "| same allocations as sim | load average |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for n in sizes:
        runs = []
        for seed in range(1, repeat + 1):
            r = agents_rounds(n, timeout, topology, seed)
            r["topology"], r["seed"] = topology, seed
            out.append(r)
            runs.append(r)

        def pool(key: str, runs: list[dict[str, Any]] = runs) -> list[float]:
            return [x for r in runs for x in r[key]]

        def mm(xs: list[float]) -> str:
            return f"{statistics.median(xs):.0f} / {max(xs):.0f} ms" if xs else "-"

        def med(xs: list[float]) -> str:
            return f"{statistics.median(xs):.0f}" if xs else "-"
        aw = pool("award")
        award = (f"**{statistics.median(aw):.0f}** / {pct(aw, 0.9):.0f} / {max(aw):.0f} ms"
                 if aw else "-")
        got = pool("received")
        reached = f"{min(got):.0f}-{max(got):.0f} of {n}" if got else "-"
        verdicts = sorted({r["verdict"] for r in runs})
        same = sum(bool(r["same"]) for r in runs)
        print(f"| {n} | {len(runs)} | {len(pool('closed'))} | {mm(pool('alloc'))} | {award} "
              f"| {reached} | {mm(pool('closed'))} | {med(pool('sim_alloc'))} / "
              f"{med(pool('sim_award'))} / {med(pool('sim_closed'))} ms | {'; '.join(verdicts)} "
              f"| {same} of {len(runs)} "
              f"| {' '.join(f'{x:.1f}' for x in runs[-1]['load'])} |", flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--sizes", default="6,20,50")
    p.add_argument("--rounds", type=int, default=40)
    p.add_argument("--warmup", type=int, default=5)
    p.add_argument("--topology", choices=["mesh", "router"], default="mesh")
    p.add_argument("--idle", type=float, default=5.0,
                   help="seconds to measure the idle team's CPU before the rounds (0: skip)")
    p.add_argument("--json", help="also write the raw numbers here")
    p.add_argument("--agents", action="store_true", help="the real agents (see above)")
    p.add_argument("--timeout", type=float, default=150.0, help="wall seconds per mission")
    p.add_argument("--repeat", type=int, default=1,
                   help="--agents: missions per size (seeds 1..K), latencies pooled")
    p.add_argument("--bidder", help=argparse.SUPPRESS)
    p.add_argument("--connect", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.bidder:
        run_bidder(args.bidder, args.connect, args.topology, lifetime=600.0)
        return
    out: list[dict[str, Any]] = []
    if args.agents:
        agents_main([int(x) for x in args.sizes.split(",")], args.timeout, out, args.topology,
                    args.repeat)
        if args.json:
            with open(args.json, "w") as f:
                json.dump(out, f, indent=1)
        return
    print(f"topology {args.topology}, {args.rounds} rounds after {args.warmup} warm-up rounds")
    print("| robots | live round median | p90 | max | bids in (median) | lost | joined in "
          "| idle CPU of the robot processes | sim round (simulated) | sim wall per round |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n in [int(x) for x in args.sizes.split(",")]:
        live = live_rounds(n, args.rounds, args.warmup, args.topology, args.idle)
        idle = live["idle_cores"]
        idle_s = "-" if idle is None else f"{idle:.2f} cores"
        sim = sim_rounds(n, args.rounds, args.warmup)
        out.append({"live": live, "sim": sim})
        lat = live["lat"]
        print(f"| {n} | {statistics.median(lat):.1f} ms | {pct(lat, 0.9):.1f} ms "
              f"| {max(lat):.1f} ms | {statistics.median(live['bids']):.1f} ms "
              f"| {live['lost']} | {live['joined_s']:.1f} s | {idle_s} "
              f"| {statistics.median(sim['lat']):.1f} ms | {sim['wall_ms_per_round']:.2f} ms |",
              flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
