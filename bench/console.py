"""The operator's console benchmarks: request-to-award latency live, and the dashboard's pace.

    python bench/console.py award --sizes 6,50 --requests 8      # live, router topology
    python bench/console.py award --sizes 6 --baseline           # and with the old settle
    python bench/console.py dashboard --robots 50 --seconds 20   # Chromium on a 50-robot run
    python bench/console.py fields --robots 50                   # a new task's D per robot

`award`: a generated centralized mission (`bench/live.py`'s, plus an anchor task released at
t = 45 s so the mission outlasts the requests) launched with `start_team` through the router
topology at speed 1, the world serving the console. Once the mission runs, `--requests` tasks
are posted to `POST /api/tasks` two seconds apart. For each: the wall time just before the
request (converted to mission time with the world's epoch), and the first receipt of the award
by every robot (the `award_received` observation each robot's exchange agent files in its KB)
of the first MRTA process that assigns the task. Reported: median / p90 / max over the
requests of "request -> every robot has the award", and its two parts, request -> the
announcement of that process and announcement -> every robot has the award.

With `--baseline`, each size runs twice: first with `world.request_settle: 0.05` (before, a
request's trigger waited the 0.05 s settle of every trigger), then with the default (its
process starts when the auctioneer takes the request in). A second table splits each request's
time into stages (`STAGES`), from the world's mission timeline (one clock: one machine), and
another counts the run's MRTA processes, the starts the burst limit held back
(`processes_throttled`), the requests the auctioneer took in while another process was open
(one still collecting bids is superseded, `process_aborted`; one awarding or executing is
waited for: the settle stage) and the processes so superseded.

`fields`: the CPU a live robot's bid spends on a task added at run time, its cost D: for
every robot of the `award` mission's map and the places its requests put tasks, the whole
distance field (as before) against the search bounded just past the robot (now), the same
floats checked, in one process.

`dashboard`: a generated N-robot mission simulated on the wall clock (speed 1) in this
process, its console on 127.0.0.1, and Debian's Chromium (Playwright, headless) on the page
for `--seconds`. The page's harness (`window.bnmrtaStats`) counts the websocket messages it
received, the sequence numbers it missed, the lag of each message (server send -> received)
and of its drawing (server send -> the next animation frame drew it), and the page's frame
rate and how often it drew the map; Chromium's DevTools metrics give how busy the page's main
thread was (its tasks, and their script, style and layout parts, as a share of the wall time);
the server counts what it sent. Baseline in the same run:
the frames the simulation made (one per 0.1 wall s is the target) and those of them that
changed the view (a robot moved, an event): the websocket should pass each of these on in a
message of its own.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent))
from live import agents_mission, first_receipts, pct  # shared with the sibling benchmark

TOKEN = "bench-console-token-0123456789"
#: `--baseline`: the settle every trigger waited before requests started their process at once
BASELINE_SETTLE = 0.05
#: the stages of request -> every robot has the award, from the mission timeline
STAGES = {
    "post": "the POST until the console's sender published the request (`request_sent`)",
    "to auctioneer": "until the auctioneer took it in (its `request_received`)",
    "settle": "until its announcement",
    "bids": "announcement until the allocation (every bid in, the solver)",
    "award": "allocation until the last robot's first receipt of the award",
}
AUTH = {"Authorization": f"Bearer {TOKEN}"}


def _award_mission(n: int, request_settle: float | None) -> dict[str, Any]:
    doc = agents_mission(n, seed=1)
    side = max(2, int(n ** 0.5 + 0.999))
    doc["tasks"].append({"id": "ANCHOR", "robots": 1, "skills": ["driving", "camera"],
                         "target": [float(10 * side), float(10 * side)],
                         "release": "t=45", "priority": "low"})
    doc["world"] = {"time_limit": 400.0}
    if request_settle is not None:
        doc["world"]["request_settle"] = request_settle
    return doc


def award_run(n: int, requests: int, topology: str,
              request_settle: float | None = None) -> dict[str, Any]:
    from bnmrta.mission.team import free_loopback_port, start_team

    doc = _award_mission(n, request_settle)
    robots = [r["id"] for r in doc["robots"]]
    cams = [r for r in doc["robots"] if "camera" in r["skills"]]
    with tempfile.TemporaryDirectory(prefix="bnmrta-bench-console-") as tmp:
        path = Path(tmp) / "mission.json"
        path.write_text(json.dumps(doc))
        report = Path(tmp) / "report"
        port = free_loopback_port()
        team = start_team(path, report, speed=1.0, timeout=300.0, topology=topology,
                          world_log=Path(tmp) / "world.log", console=("127.0.0.1", port),
                          console_token=TOKEN)
        posted: dict[str, float] = {}
        ids: dict[str, str] = {}            # task -> the id of the request that added it
        try:
            api = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10)
            deadline = time.monotonic() + 180
            while time.monotonic() < deadline:
                try:
                    if api.get("/api/processes").json():
                        break
                except httpx.HTTPError:
                    pass
                time.sleep(0.2)
            time.sleep(2.0)
            for k in range(requests):
                tid = f"REQ{k + 1}"
                near = cams[k % len(cams)]["position"]
                body = {"id": tid, "skills": ["driving", "camera"], "priority": "high",
                        "target": [near[0] + 3.0, near[1] + 3.0]}
                posted[tid] = time.time()
                r = api.post("/api/tasks", json=body, headers=AUTH)
                if r.status_code != 202:
                    raise RuntimeError(f"{tid}: {r.status_code} {r.text}")
                ids[tid] = str(r.json()["request"]["id"])
                time.sleep(2.0)
            code = team.world.wait(timeout=400)
        finally:
            team.close()
        live = json.loads((report / "live.json").read_text())
        events = json.loads((report / "timeline.json").read_text())
        first = first_receipts(report / "kb", robots)
    epoch = float(live["epoch"])
    ann = {e["process"]: e for e in events if e["kind"] == "announcement"}
    alloc = {e["process"]: float(e["t"]) for e in events if e["kind"] == "allocation"}
    closed = {e["process"]: float(e["t"]) for e in events
              if e["kind"] in ("process_closed", "process_aborted")}
    waited = 0                          # requests taken in while another process was open
    total, to_ann, ann_award, reached = [], [], [], []
    parts: dict[str, list[float]] = {k: [] for k in STAGES}
    for tid, wall in posted.items():
        t0 = wall - epoch                      # speed 1: mission seconds = wall seconds
        proc = next((e["process"] for e in events if e["kind"] == "allocation"
                     and tid in e["assignments"]), None)
        if proc is None or proc not in first:
            continue
        last = max(first[proc].values())
        a = float(ann[proc]["t"])
        total.append((last - t0) * 1000)
        to_ann.append((a - t0) * 1000)
        ann_award.append((last - a) * 1000)
        reached.append(len(first[proc]))
        rid = ids[tid]
        sent = next(float(e["t"]) for e in events
                    if e["kind"] == "request_sent" and e["request"] == rid)
        taken = next(float(e["t"]) for e in events if e["kind"] == "request_received"
                     and e["request"] == rid and e["robot"] == ann[proc]["robot"])
        waited += any(float(o["t"]) < taken < closed.get(q, math.inf)
                      for q, o in ann.items() if q != proc)
        for k, dt in zip(STAGES, (sent - t0, taken - sent, a - taken, alloc[proc] - a,
                                  last - alloc[proc]), strict=True):
            parts[k].append(dt * 1000)
    return {"n": n, "topology": topology, "request_settle": request_settle, "code": code,
            "verdict": live["verdict"], "total": total, "to_announcement": to_ann,
            "announcement_to_award": ann_award, "stages": parts, "reached": reached,
            "requests": len(posted), "load": os.getloadavg(), "waited_for_open": waited,
            "throttled": sum(e["kind"] == "processes_throttled" for e in events),
            "superseded": sum(e["kind"] == "process_aborted" for e in events),
            "processes": len(ann)}


def _med(xs: list[float]) -> str:
    return f"{statistics.median(xs):.0f}" if xs else "-"


def award_main(sizes: list[int], requests: int, topology: str, baseline: bool,
               out: list[Any]) -> None:
    print(f"request -> every robot has the award; live, topology {topology}, speed 1, "
          f"{requests} requests per size")
    print("| robots | request settle | requests measured | request -> every robot has the award "
          "(median / p90 / max) | request -> announcement (median) "
          "| announcement -> every robot has the award (median) | robots reached "
          "| verdict | load average |")
    print("|---|---|---|---|---|---|---|---|---|")
    runs = []
    for n in sizes:
        for settle in ((BASELINE_SETTLE, None) if baseline else (None,)):
            r = award_run(n, requests, topology, settle)
            out.append(r)
            runs.append(r)
            tot = r["total"]
            main = (f"**{statistics.median(tot):.0f}** / {pct(tot, 0.9):.0f} / "
                    f"{max(tot):.0f} ms" if tot else "-")
            reached = (f"{min(r['reached'])}-{max(r['reached'])} of {n}" if r["reached"]
                       else "-")
            label = "0 (default)" if settle is None else f"{settle:g} (before)"
            print(f"| {n} | {label} | {len(tot)} of {r['requests']} | {main} "
                  f"| {_med(r['to_announcement'])} ms | {_med(r['announcement_to_award'])} ms "
                  f"| {reached} | {r['verdict']} "
                  f"| {' '.join(f'{x:.1f}' for x in r['load'])} |", flush=True)
    print()
    print("| robots | request settle | MRTA processes | starts held by the burst limit "
          "| requests taken in while another process was open | processes a request "
          "superseded |")
    print("|---|---|---|---|---|---|")
    for r in runs:
        label = "0 (default)" if r["request_settle"] is None else f"{r['request_settle']:g}"
        print(f"| {r['n']} | {label} | {r['processes']} | {r['throttled']} "
              f"| {r['waited_for_open']} of {len(r['total'])} | {r['superseded']} |")
    print()
    print("where the time goes (median ms): " + ", ".join(
        f"{k}: {STAGES[k]}" for k in STAGES))
    print("| robots | request settle | " + " | ".join(STAGES) + " |")
    print("|---|---|" + "---|" * len(STAGES))
    for r in runs:
        label = "0 (default)" if r["request_settle"] is None else f"{r['request_settle']:g}"
        print(f"| {r['n']} | {label} | "
              + " | ".join(_med(r["stages"][k]) for k in STAGES) + " |")


#: Chromium's own accounting of the page's main thread (DevTools `Performance.getMetrics`,
#: seconds): all its tasks, and the script, style and layout parts of them
PAGE_METRICS = ("TaskDuration", "ScriptDuration", "RecalcStyleDuration", "LayoutDuration")


def _page_metrics(cdp: Any) -> dict[str, float]:
    got = {m["name"]: float(m["value"]) for m in cdp.send("Performance.getMetrics")["metrics"]}
    return {k: got.get(k, 0.0) for k in PAGE_METRICS}


def dashboard_main(robots: int, seconds: float, out: list[Any]) -> None:
    from playwright.sync_api import sync_playwright

    from bnmrta.io.mission_file import mission_from_document
    from bnmrta.serve.app import create_app
    from bnmrta.serve.server import ConsoleServer
    from bnmrta.serve.simulated import SimulatedRun

    doc = agents_mission(robots, seed=1)
    doc["tasks"].append({"id": "ANCHOR", "robots": 1, "skills": ["driving", "camera"],
                         "target": [0.0, 0.0], "release": f"t={seconds + 30:g}"})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mission = mission_from_document(doc, "bench")
    run = SimulatedRun(mission, speed=1.0)
    changed = [0, 0]        # frames that changed the view (a message is due), the last rev

    def count() -> None:    # on the run's thread, after each frame
        rev = run.hub.view.rev
        if rev != changed[1]:
            changed[0] += 1
            changed[1] = rev
    run.hub.listen(count)
    run.start()
    app = create_app(run.source, TOKEN)
    server = ConsoleServer(app, port=0).start()
    flags = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
             "--disable-component-update", "--no-first-run"]
    try:
        with sync_playwright() as p:
            b = p.chromium.launch(executable_path="/usr/bin/chromium", headless=True,
                                  args=flags)
            page = b.new_page(viewport={"width": 1400, "height": 900})
            page.goto(server.url + "/")
            page.wait_for_selector(f"#robots tbody tr[data-id='R{robots}']", timeout=30_000)
            cdp = page.context.new_cdp_session(page)
            cdp.send("Performance.enable")
            m0 = _page_metrics(cdp)
            s0 = page.evaluate("({...bnmrtaStats, lags: [], renders: [], pending: []})")
            assert run.feed is not None
            sent0, made0, w0 = app.state.stats["ws_sent"], run.feed.frames, time.monotonic()
            changed0 = changed[0]
            time.sleep(seconds)
            stats = page.evaluate("bnmrtaStats")
            m1 = _page_metrics(cdp)
            sent, wall = app.state.stats["ws_sent"] - sent0, time.monotonic() - w0
            made, due = run.feed.frames - made0, changed[0] - changed0
            b.close()
    finally:
        server.stop()
        run.stop()
    lags = [x * 1000 for x in stats["lags"][-(stats["received"] - s0["received"]):]]
    renders = [x * 1000 for x in stats["renders"][-(stats["received"] - s0["received"]):]]
    got = stats["received"] - s0["received"]
    frames = stats["frames"] - s0["frames"]
    r = {"robots": robots, "seconds": wall, "sent": sent, "received": got,
         "missed": stats["missed"] - s0["missed"], "frames_per_s": made / wall,
         "changed_per_s": due / wall, "draws_per_s": (stats.get("draws", 0)
                                                      - s0.get("draws", 0)) / wall,
         "sent_per_s": sent / wall, "received_per_s": got / wall,
         "lag_ms": [statistics.median(lags), pct(lags, 0.9), max(lags)],
         "render_ms": [statistics.median(renders), pct(renders, 0.9), max(renders)],
         "fps": frames / wall, "long_frames": stats["longFrames"] - s0["longFrames"],
         "page_busy": {k: (m1[k] - m0[k]) / wall for k in PAGE_METRICS},
         "load": os.getloadavg()}
    out.append(r)
    print(f"dashboard, {robots} robots simulated at speed 1, {wall:.1f} s in headless Chromium")
    print("| robots | frames made / with a change / updates sent / received per s | missed "
          "| receive lag (median / p90 / max) | drawn lag (median / p90 / max) "
          "| page frames / map draws per s | frames over 50 ms "
          "| page main thread busy (all / script / style / layout) | load average |")
    print("|---|---|---|---|---|---|---|---|---|")
    busy = r["page_busy"]
    print(f"| {robots} | {r['frames_per_s']:.1f} / {r['changed_per_s']:.1f} / "
          f"{r['sent_per_s']:.1f} / {r['received_per_s']:.1f} "
          f"| {r['missed']} | {' / '.join(f'{x:.0f}' for x in r['lag_ms'])} ms "
          f"| {' / '.join(f'{x:.0f}' for x in r['render_ms'])} ms | {r['fps']:.0f} / "
          f"{r['draws_per_s']:.0f} | {r['long_frames']} "
          f"| {' / '.join(f'{100 * busy[k]:.0f}' for k in PAGE_METRICS)} % "
          f"| {' '.join(f'{x:.1f}' for x in r['load'])} |", flush=True)


def fields_main(robots: int, rounds: int, out: list[Any]) -> None:
    """A new task's cost D for every robot of the award benchmark's map, as each live robot
    computes it in its bid: the whole distance field (before) against the search bounded
    just past the robot (`GridCache(one_robot=True)`, now), alternated per robot on fresh
    grids (graph built outside the timing), the same floats checked."""
    import math

    from bnmrta.core.domain import Mission
    from bnmrta.world.grid import mission_grid
    from bnmrta.world.travel import path_lengths

    mission = Mission.model_validate(_award_mission(robots, None))
    cams = [r for r in mission.robots if "camera" in r.skills]
    whole: list[float] = []
    near: list[float] = []
    for k in range(rounds):
        p = cams[k % len(cams)].position
        goal = (p[0] + 3.0, p[1] + 3.0)        # where the benchmark's k-th request puts it
        for r in mission.robots:
            got = []
            for times, bounded in ((whole, False), (near, True)):
                g = mission_grid(mission)
                g._build()
                t0 = time.perf_counter()
                got.append(path_lengths(g, [r.position], [goal], near=bounded))
                times.append((time.perf_counter() - t0) * 1000)
            if got[0].tolist() != got[1].tolist() or not math.isfinite(float(got[0][0, 0])):
                raise RuntimeError(f"{r.id}: bounded {got[1]} != whole {got[0]}")
    print(f"a new task's cost D per robot ({robots} robots, {rounds} task positions, "
          f"{len(whole)} robot-task pairs, same floats in every pair); load "
          + " ".join(f"{x:.1f}" for x in os.getloadavg()))
    print("| search | median | mean | p90 | max |")
    print("|---|---|---|---|---|")
    for name, xs in (("whole field (before)", whole), ("bounded (now)", near)):
        print(f"| {name} | {statistics.median(xs):.3f} ms | {statistics.mean(xs):.3f} ms "
              f"| {pct(xs, 0.9):.3f} ms | {max(xs):.3f} ms |")
    print(f"bounded / whole, means: {statistics.mean(near) / statistics.mean(whole):.2f}")
    out.append({"robots": robots, "whole_ms": whole, "bounded_ms": near})


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawTextHelpFormatter)
    sub = p.add_subparsers(dest="what", required=True)
    a = sub.add_parser("award")
    a.add_argument("--sizes", default="6,50")
    a.add_argument("--requests", type=int, default=8)
    a.add_argument("--topology", choices=["mesh", "router"], default="router")
    a.add_argument("--baseline", action="store_true",
                   help=f"also run each size with world.request_settle {BASELINE_SETTLE:g} "
                        "(requests waited the settle of every trigger)")
    d = sub.add_parser("dashboard")
    d.add_argument("--robots", type=int, default=50)
    d.add_argument("--seconds", type=float, default=20.0)
    f = sub.add_parser("fields")
    f.add_argument("--robots", type=int, default=50)
    f.add_argument("--rounds", type=int, default=8)
    for x in (a, d, f):
        x.add_argument("--json", help="also write the raw numbers here")
    args = p.parse_args()
    out: list[Any] = []
    if args.what == "award":
        award_main([int(x) for x in args.sizes.split(",")], args.requests, args.topology,
                   args.baseline, out)
    elif args.what == "fields":
        fields_main(args.robots, args.rounds, out)
    else:
        dashboard_main(args.robots, args.seconds, out)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
