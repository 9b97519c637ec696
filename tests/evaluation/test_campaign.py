"""`bnmrta evaluate`: campaign files, a real Dask cluster (local, and a scheduler and worker
started here on 127.0.0.1), Parquet results written as they arrive, resuming, failures kept,
bad input refused before anything is written."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from bnmrta.cli.app import app
from bnmrta.errors import InputError
from bnmrta.evaluation.campaign import load_campaign
from bnmrta.evaluation.families import generate
from bnmrta.evaluation.runner import evaluate, pending_units
from bnmrta.evaluation.runs import ATTEMPT_COLUMNS, MISSION_COLUMNS
from bnmrta.mission.simulate import run_mission

from .conftest import SMALL_SAR, write_campaign

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent


def _one_line(output: str) -> str:
    lines = [ln for ln in output.splitlines() if ln.strip()]
    assert len(lines) == 1, output
    return lines[0]


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The small campaign run once on a local cluster of two worker processes."""
    folder = tmp_path_factory.mktemp("campaign")
    path = write_campaign(folder)
    out = folder / "out"
    res = CliRunner().invoke(app, ["evaluate", str(path), "--out", str(out), "--workers", "2"])
    assert res.exit_code == 0, res.output
    assert "8 runs on 2 workers" in res.output
    return path, out


def test_results_are_one_row_per_mission_and_policy_readable_with_pandas(
        finished: tuple[Path, Path]) -> None:
    _, out = finished
    m = pd.read_parquet(out / "missions.parquet")
    a = pd.read_parquet(out / "attempts.parquet")
    assert list(m.columns) == list(MISSION_COLUMNS) and list(a.columns) == list(ATTEMPT_COLUMNS)
    assert len(m) == 2 * 2 * 2                    # cells x missions x policies
    assert set(m["policy"]) == {"exact/networks/expert", "exact/cost"}
    assert sorted(set(m["seed"])) == [5, 6] and m["error"].isna().all()
    assert set(m["cell"]) == {"search_rescue[gather=False,obstacles=3,robots=3,sites=1]",
                              "warehouse[aisles=2,orders=2,pair_share=0.0,robots=3,scans=1]"}
    assert (m["completed"] <= m["tasks"]).all() and (m["mrta_processes"] >= 1).all()
    assert len(a) == int(m["attempts"].sum()) > 0
    assert a["predicted"].between(0, 1).all()
    assert set(a["outcome"]) <= {True, False}
    # the bids of the cost policy are scores above the threshold; the networks' are rates
    cost = a[a["policy"] == "exact/cost"]["predicted"]
    assert (cost > 0.05).all()
    assert not (out / "parts").exists() or not any((out / "parts").iterdir())


def test_every_policy_ran_the_same_mission_as_run_mission_would(
        finished: tuple[Path, Path]) -> None:
    """Common random numbers: the campaign's row is what running the generated mission with
    that policy gives, for every policy (the same mission, the same seed)."""
    _, out = finished
    m = pd.read_parquet(out / "missions.parquet")
    row = m[(m["family"] == "search_rescue") & (m["seed"] == 6)
            & (m["policy"] == "exact/cost")].iloc[0]
    mission = generate("search_rescue", 6, SMALL_SAR).model_copy(update={"rates": "cost"})
    r = run_mission(mission, 6, stall_limit=120.0)
    assert bool(row["success"]) == r.success and int(row["events"]) == r.events_run
    assert float(row["end_time"]) == pytest.approx(r.end_time, abs=1e-9)
    assert int(row["mrta_processes"]) == len(r.processes)


def test_the_report_has_its_figures(finished: tuple[Path, Path]) -> None:
    _, out = finished
    text = (out / "report.md").read_text()
    assert "# Campaign small" in text and "![success rate per policy](success.png)" in text
    assert "## Paired differences against exact/networks/expert" in text
    for png in ("success.png", "paired.png", "reliability.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # calibrated per table set: the networks policy's attempts, P(H=Yes | C=Yes, evidence)
    a = pd.read_parquet(out / "attempts.parquet")
    nets = a[a["policy"] == "exact/networks/expert"]
    assert nets["p_success"].between(0, 1).all()
    assert (nets["p_success"] >= nets["predicted"] - 1e-12).all()     # the joint is smaller
    assert f"| expert | all | {len(nets)} |" in text


def test_a_rerun_of_a_finished_campaign_runs_nothing(finished: tuple[Path, Path]) -> None:
    path, out = finished
    before = pd.read_parquet(out / "missions.parquet")
    res = CliRunner().invoke(app, ["evaluate", str(path), "--out", str(out), "--workers", "1"])
    assert res.exit_code == 0, res.output
    assert "0 runs on 1 workers" in res.output and "(8 already done" in res.output
    after = pd.read_parquet(out / "missions.parquet")
    pd.testing.assert_frame_equal(before, after)


def test_a_stopped_campaign_resumes_without_repeating_finished_missions(tmp_path: Path) -> None:
    """Ctrl-C (SIGINT) a real `bnmrta evaluate` once the first results are on disk (written
    after each unit here, so the interrupt lands with most of the campaign still to run); the
    rerun runs only what is missing, and nothing is there twice."""
    path = write_campaign(tmp_path, missions=10)
    out = tmp_path / "out"
    cmd = [str(BIN / "bnmrta"), "evaluate", str(path), "--out", str(out), "--workers", "1",
           "--flush-every", "0"]
    # SIGINT as a terminal delivers it, also when these tests run in a background job (whose
    # children inherit SIGINT ignored, and Python then raises no KeyboardInterrupt)
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and not list((out / "parts").glob("*.missions.parquet")
                                                   if (out / "parts").exists() else []):
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)
    text, _ = proc.communicate(timeout=120)
    assert proc.returncode == 130, text
    assert "interrupted" in text
    campaign = load_campaign(path)
    from bnmrta.evaluation.results import ResultStore

    store = ResultStore(out, campaign.fingerprint(), {})
    kept = store.done()
    total = len(campaign.units()) * len(campaign.policies)
    assert 0 < len(kept) < total
    res = CliRunner().invoke(app, ["evaluate", str(path), "--out", str(out), "--workers", "1"])
    assert res.exit_code == 0, res.output
    assert f"{total - len(kept)} runs on 1 workers" in res.output
    m = pd.read_parquet(out / "missions.parquet")
    assert len(m) == total and not m.duplicated(["cell", "seed", "policy"]).any()
    a = pd.read_parquet(out / "attempts.parquet")
    assert len(a) == int(m["attempts"].sum())
    assert not a.duplicated(["cell", "seed", "policy", "robot", "task", "started"]).any()


def test_a_failed_mission_is_recorded_with_its_error(tmp_path: Path) -> None:
    path = write_campaign(tmp_path, missions=1, families=[
        {"family": "search_rescue", "params": SMALL_SAR}], policies=[
        {"allocation": "exact"}, {"name": "buggy", "allocation":
                                  "tests.evaluation.plugins:explode"}])
    outcome = evaluate(load_campaign(path), tmp_path / "out", workers=1)
    assert (outcome.runs, outcome.errors) == (2, 1)
    m = pd.read_parquet(tmp_path / "out" / "missions.parquet").set_index("policy")
    assert m.loc["buggy", "success"] == False  # noqa: E712 (a numpy bool)
    assert "the plug-in allocator exploded" in m.loc["buggy", "error"]
    assert m.loc["buggy", "verdict"] == "error"
    assert pd.isna(m.loc["exact/networks/expert", "error"])


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_an_existing_cluster_runs_it_with_scheduler(tmp_path: Path) -> None:
    """A real `dask scheduler` and `dask worker` started here on 127.0.0.1; the campaign, with a
    plug-in policy the worker must import, runs on them with --scheduler."""
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    sched = subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port",
                              str(port), "--no-dashboard"], cwd=tmp_path, env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = subprocess.Popen([str(BIN / "dask"), "worker", addr, "--nthreads", "1",
                               "--nworkers", "1", "--no-dashboard", "--host", "127.0.0.1"],
                              cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    try:
        path = write_campaign(tmp_path, missions=1, policies=[
            {"allocation": "exact"},
            {"name": "mine", "allocation": "tests.evaluation.plugins:solve",
             "rates": "tests.evaluation.plugins:model"}])
        out = tmp_path / "out"
        res = CliRunner().invoke(app, ["evaluate", str(path), "--out", str(out),
                                       "--scheduler", addr])
        assert res.exit_code == 0, res.output
        assert "4 runs on 1 workers" in res.output
        m = pd.read_parquet(out / "missions.parquet")
        assert len(m) == 4 and m["error"].isna().all()
        assert set(m["policy"]) == {"exact/networks/expert", "mine"}
    finally:
        for p in (worker, sched):
            p.send_signal(signal.SIGINT)
        for p in (worker, sched):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()


def test_an_unreachable_scheduler_is_one_line_exit_two_nothing_written(
        small_campaign: Path, tmp_path: Path) -> None:
    addr = f"tcp://127.0.0.1:{_free_port()}"
    out = tmp_path / "never"
    res = CliRunner().invoke(app, ["evaluate", str(small_campaign), "--out", str(out),
                                   "--scheduler", addr])
    assert res.exit_code == 2
    line = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert len(line) == 1 and line[0].startswith(f"error: {addr}: cannot reach the Dask "
                                                 "scheduler")
    assert not out.exists()


@pytest.mark.parametrize(("update", "field", "says"), [
    ({"families": [{"family": "mars_rover"}]}, "families[0].family",
     "unknown family 'mars_rover'"),
    ({"families": [{"family": "warehouse", "params": {"robots": -1}}]},
     "families[0].params.robots", "must be at least 1"),
    ({"families": [{"family": "warehouse", "grid": {"size": [60, "big"]}}]},
     "families[0].size", "must be a number"),
    ({"policies": [{"allocation": "fastest"}]}, "policies[0].allocation",
     "unknown allocator 'fastest'"),
    ({"policies": [{"rates": "oracle"}]}, "policies[0].rates", "unknown rate model 'oracle'"),
    ({"policies": [{"allocation": "no_such.module:solve"}]}, "policies[0].allocation",
     "cannot import 'no_such.module'"),
    ({"policies": [{"tables": "no-such-tables"}]}, "policies[0].tables", "no-such-tables"),
    ({"policies": [{"allocation": "exact"}, {"allocation": "exact"}]}, "policies",
     "two policies are called 'exact/networks/expert'"),
    ({"missions": 0}, "missions", "greater than or equal to 1"),
    ({"colour": "red"}, "colour", "Extra inputs are not permitted"),
    ({"world": {"tick": -1}}, "world.tick", "greater than or equal to 0.01"),
])
def test_a_bad_campaign_is_one_line_naming_the_file_and_field(
        tmp_path: Path, update: dict[str, object], field: str, says: str) -> None:
    path = write_campaign(tmp_path, **update)
    with pytest.raises(InputError) as e:
        load_campaign(path)
    assert str(e.value).startswith(f"{path}: {field}: ") and says in str(e.value)
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["evaluate", str(path), "--out", str(out)])
    assert res.exit_code == 2
    assert _one_line(res.output).startswith(f"error: {path}: {field}: ")
    assert not out.exists()


def test_another_campaigns_folder_is_refused(finished: tuple[Path, Path],
                                             tmp_path: Path) -> None:
    _, out = finished
    other = write_campaign(tmp_path, seed=99)
    res = CliRunner().invoke(app, ["evaluate", str(other), "--out", str(out)])
    assert res.exit_code == 2
    assert _one_line(res.output) == (f"error: {out}: --out: holds the results of another "
                                     "campaign (or another version of this one); give a new "
                                     "folder")


def test_pending_units_are_the_missing_policies_of_each_mission(small_campaign: Path) -> None:
    c = load_campaign(small_campaign)
    units = c.units()
    done = {(units[0].cell.key, units[0].seed, "exact/cost"),
            (units[1].cell.key, units[1].seed, "exact/cost"),
            (units[1].cell.key, units[1].seed, "exact/networks/expert")}
    todo = pending_units(c, done)
    assert [(u, [p.id for p in ps]) for u, ps in todo][:2] == [
        (units[0], ["exact/networks/expert"]),
        (units[2], ["exact/networks/expert", "exact/cost"])]
    assert len(todo) == len(units) - 1


def test_the_loop_closes_train_on_the_attempts_then_evaluate_with_the_learned_tables(
        finished: tuple[Path, Path], tmp_path: Path) -> None:
    """evaluate (expert tables) -> bnmrta train on attempts.parquet -> evaluate with the learned
    tables on fresh seeds."""
    from bnmrta.io.tables_file import load_tables
    from bnmrta.learning.store import attempt_tasks, read_attempts_parquet

    _, out = finished
    attempts = pd.read_parquet(out / "attempts.parquet")
    records = read_attempts_parquet(out / "attempts.parquet")
    assert len(records) == len(attempts)
    assert [r.h for r in records] == list(attempts["outcome"])
    assert all(r.c and all(r.skills.values()) for r in records)    # J: has the skill
    tasks = attempt_tasks(out / "attempts.parquet")
    assert tasks["detect1"] == ("driving", "camera", "sensor")
    assert tasks["order1"] == ("driving", "arm", "sensor")
    learned = tmp_path / "learned.yaml"
    res = CliRunner().invoke(app, ["train", str(out / "attempts.parquet"), "--out",
                                   str(learned)])
    assert res.exit_code == 0, res.output
    assert f"trained on {len(records)} records" in res.output
    ts = load_tables(str(learned))
    assert ts.normalised and ts.f_for("detect1") is not ts.f_for("order1")
    path = write_campaign(tmp_path, seed=500, missions=1, policies=[
        {"allocation": "exact", "rates": "networks", "tables": "learned.yaml"}])
    after = tmp_path / "after"
    outcome = evaluate(load_campaign(path), after, workers=1)
    assert outcome.runs == 2 and outcome.errors == 0
    m = pd.read_parquet(after / "missions.parquet")
    assert set(m["policy"]) == {"exact/networks/learned"} and set(m["seed"]) == {500}


def test_records_other_than_attempts_need_their_mission(tmp_path: Path) -> None:
    csv = tmp_path / "r.csv"
    csv.write_text("task,A,B,C,D,E,H,driving\nT1,0,ST,Y,3,3.3,Y,1\n")
    res = CliRunner().invoke(app, ["train", str(csv), "--out", str(tmp_path / "t.yaml")])
    assert res.exit_code == 2
    assert _one_line(res.output).startswith(f"error: {csv}: --mission: records other than")
    assert not (tmp_path / "t.yaml").exists()


def test_a_run_past_the_process_budget_is_a_failed_mission_saying_so() -> None:
    """A livelocked run (the same task failing and re-awarded again and again) would run to
    the time limit; the campaign stops it at its budget of MRTA processes instead."""
    from bnmrta.core.tables import expert_tables
    from bnmrta.evaluation.campaign import Cell, PolicySpec, Unit
    from bnmrta.evaluation.runs import run_unit

    unit = Unit(Cell("search_rescue", "search_rescue", tuple(sorted(SMALL_SAR.items()))), 5)
    free = run_unit(unit, [PolicySpec()], {"expert": expert_tables()}, ["expert"], "c", {})
    assert free.missions[0]["mrta_processes"] >= 2
    capped = run_unit(unit, [PolicySpec()], {"expert": expert_tables()}, ["expert"], "c", {},
                      max_processes=1)
    row = capped.missions[0]
    assert row["success"] is False and row["error"] is None
    assert row["verdict"] == "stopped after 1 MRTA processes (a re-allocation livelock)"
    assert capped.attempts == []


def test_two_evaluations_of_one_folder_do_not_mix(small_campaign: Path, tmp_path: Path) -> None:
    """The folder is locked while a campaign runs: a second one is refused, one line."""
    from bnmrta.evaluation.results import ResultStore

    out = tmp_path / "out"
    c = load_campaign(small_campaign)
    first = ResultStore(out, c.fingerprint(), {})
    first.lock()
    try:
        res = CliRunner().invoke(app, ["evaluate", str(small_campaign), "--out", str(out),
                                       "--workers", "1"])
        assert res.exit_code == 2
        assert _one_line(res.output) == (f"error: {out}: --out: another bnmrta evaluate is "
                                         "running on this folder")
    finally:
        first.unlock()


#: the table sets the study learned (campaigns/, beside the campaigns that use them)
TABLE_FILES = ("thesis-learned", "thesis-held-out")


def test_the_shipped_campaigns_load_with_their_table_sets() -> None:
    shipped = Path(__file__).resolve().parents[2] / "campaigns"
    ids = {p.stem: [pol.id for pol in load_campaign(p).policies]
           for p in sorted(shipped.glob("*.yaml")) if p.stem not in TABLE_FILES}
    assert ids["thesis-after"] == ["exact/networks/expert", "exact/networks/thesis-learned",
                                   "exact/networks/thesis-held-out", "exact/cost"]
    assert set(ids) == {"plugin", "quick", "thesis", "thesis-after"}
    from bnmrta.io.tables_file import load_tables
    for name in TABLE_FILES:
        meta = load_tables(str(shipped / f"{name}.yaml")).meta
        assert meta["initial_tables"] == "expert"
    held = load_tables(str(shipped / "thesis-held-out.yaml")).meta
    assert (held["iterations"], held["held_out"]["best_updates"]) == (8, 8)

