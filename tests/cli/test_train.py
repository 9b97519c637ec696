"""`bnmrta train`: records (CSV, Appendix A layout or knowledge base) + mission -> table file."""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console

from bnmrta.cli.train import train_command
from bnmrta.errors import InputError
from bnmrta.io.tables_file import load_tables
from bnmrta.learning import Record, append_records, write_records_csv
from tests.learning.conftest import CH9

APPENDIX = Path(__file__).resolve().parents[2] / "src" / "bnmrta" / "data" / "records" / \
    "appendix_A.csv"


def write_mission(path: Path, cpts: str = "thesis-as-run") -> Path:
    lines = [f"name: ch9-training\ncpts: {cpts}\nrobots:",
             "  - {id: R1, skills: [driving, camera, sensor], battery: 3.3, position: [10, 5]}",
             "tasks:"]
    for t, (skills, (x, y)) in CH9.items():
        lines.append(f"  - {{id: {t}, skills: [{', '.join(skills)}], target: [{x}, {y}]}}")
    path.write_text("\n".join(lines) + "\n")
    return path


def run(*args: object) -> tuple[int, str]:
    buf = io.StringIO()
    con = Console(file=buf, width=120, force_terminal=False)
    code = train_command(*args, console=con)  # type: ignore[arg-type]
    return code, buf.getvalue()


def test_reproduces_the_thesis_from_the_issue_layout(tmp_path: Path,
                                                     appendix_records: list[Record]) -> None:
    recs = tmp_path / "records.csv"
    write_records_csv(recs, appendix_records)
    mission = write_mission(tmp_path / "ch9.yaml")
    out, plot = tmp_path / "trained.yaml", tmp_path / "ll.png"
    code, text = run(recs, mission, out, "thesis", -55860.0, None, None, plot)
    assert code == 0
    assert "augmented 219 records to 9039 (thesis)" in text
    assert "26 iterations, log-likelihood -55852.49" in text
    assert "log-likelihood reached -55860" in text
    trained, ref = load_tables(str(out)), load_tables("thesis-trained")
    for t in CH9:
        np.testing.assert_allclose(trained.f_for(t), ref.f_for(t), rtol=0, atol=1e-9)
    np.testing.assert_allclose(trained.h["*"], ref.h["*"], rtol=0, atol=1e-9)
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_knowledge_base_and_appendix_layout(tmp_path: Path,
                                            appendix_records: list[Record]) -> None:
    kb = tmp_path / "robot.sqlite"
    append_records(kb, appendix_records, source="appendix A")
    mission = write_mission(tmp_path / "ch9.yaml", cpts="expert")
    code, text = run(kb, mission, tmp_path / "a.yaml", None, None, None, 3, tmp_path / "p.svg")
    assert code == 0 and "on 219 records" in text and ": 3 iterations" in text
    assert (tmp_path / "p.svg").read_text().lstrip().startswith("<?xml")
    code, text = run(APPENDIX, mission, tmp_path / "b.yaml", None, None, None, 3, None)
    assert load_tables(str(tmp_path / "a.yaml")).to_dict()["F"] == \
        load_tables(str(tmp_path / "b.yaml")).to_dict()["F"]


def test_records_of_other_tasks_are_skipped(tmp_path: Path) -> None:
    recs = tmp_path / "r.csv"
    recs.write_text("task,A,B,C,D,E,H,driving,camera\nT7,0,ST,Y,3,3.3,Y,1,1\n"
                    "T7,0,ST,Y,30,3.3,N,1,1\nX1,0,ST,Y,3,3.3,Y,1,1\n")
    mission = write_mission(tmp_path / "m.yaml", cpts="expert")
    code, text = run(recs, mission, tmp_path / "o.yaml", None, None, 1e-4, None, None)
    assert code == 0 and "skipped 1 records of tasks not in the mission: X1" in text
    only_other = tmp_path / "x.csv"
    only_other.write_text("task,A,B,C,D,E,H\nX1,0,ST,Y,3,3.3,Y\n")
    with pytest.raises(InputError, match="no records of the mission's tasks"):
        run(only_other, mission, tmp_path / "o2.yaml", None, None, None, None, None)


@pytest.mark.parametrize(("args", "match"), [
    ({"augment": "more"}, "--augment: unknown preset 'more'"),
    ({"max_iter": 0}, "--max-iter: must be at least 1"),
    ({"tol": -1.0}, "--tol: must be a positive"),
    ({"plot": "ll.gif"}, "must be a .png, .svg or .pdf"),
])
def test_bad_options(tmp_path: Path, args: dict[str, object], match: str) -> None:
    recs = tmp_path / "r.csv"
    recs.write_text("task,A,B,C,D,E,H,driving,camera\nT7,0,ST,Y,3,3.3,Y,1,1\n")
    mission = write_mission(tmp_path / "m.yaml", cpts="expert")
    opts: dict[str, object] = {"augment": None, "until_ll": None, "tol": None, "max_iter": 2,
                               "plot": None, **args}
    if opts["plot"]:
        opts["plot"] = tmp_path / str(opts["plot"])
    with pytest.raises(InputError, match=match):
        run(recs, mission, tmp_path / "o.yaml", opts["augment"], opts["until_ll"], opts["tol"],
            opts["max_iter"], opts["plot"])


def test_bad_csv_names_line_and_column_and_writes_nothing(tmp_path: Path) -> None:
    recs = tmp_path / "r.csv"
    recs.write_text("task,A,B,C,D,E,H,driving,camera\nT7,0,ST,Y,3,3.3,Y,1,1\n"
                    "T7,0,ST,Y,3s,3.3,Y,1,1\n")
    mission = write_mission(tmp_path / "m.yaml", cpts="expert")
    out = tmp_path / "o.yaml"
    with pytest.raises(InputError) as e:
        run(recs, mission, out, None, None, None, 5, None)
    assert str(e.value) == (f"{recs}: line 3, column D: D (seconds) must be a number or blank, "
                            "not '3s'")
    assert not out.exists()


def test_the_app_turns_bad_input_into_one_line(tmp_path: Path) -> None:
    typer_testing = pytest.importorskip("typer.testing")
    from bnmrta.cli import app

    recs = tmp_path / "r.csv"
    recs.write_text("task,A,B,C,D,E,H,driving\nT7,0,ST,maybe,3,3.3,Y,1\n")
    mission = write_mission(tmp_path / "m.yaml", cpts="expert")
    res = typer_testing.CliRunner().invoke(app, ["train", str(recs), "--mission", str(mission),
                                                 "--out", str(tmp_path / "o.yaml")])
    assert res.exit_code == 2
    assert "line 2, column C" in res.output and "Traceback" not in res.output


def small_inputs(tmp_path: Path) -> tuple[Path, Path]:
    recs = tmp_path / "r.csv"
    recs.write_text("task,A,B,C,D,E,H,driving,camera\nT7,0,ST,Y,3,3.3,Y,1,1\n"
                    "T7,0,ST,Y,30,3.3,N,1,1\n")
    return recs, write_mission(tmp_path / "m.yaml", cpts="expert")


@pytest.mark.parametrize("where", ["plot under a file", "out under a file", "out is a folder",
                                   "plot is a folder"])
def test_an_output_that_cannot_be_written_writes_nothing(tmp_path: Path, where: str) -> None:
    recs, mission = small_inputs(tmp_path)
    blocker = tmp_path / "bad"
    blocker.write_text("a file, not a folder")
    (tmp_path / "dir.png").mkdir()
    out, plot = tmp_path / "ok.yaml", tmp_path / "p.png"
    option, path, message = {
        "plot under a file": ("--plot", blocker / "p.png", f"cannot write under {blocker}: it is "
                                                           "a file, not a folder"),
        "out under a file": ("--out", blocker / "ok.yaml", f"cannot write under {blocker}: it is "
                                                           "a file, not a folder"),
        "out is a folder": ("--out", tmp_path / "dir.png", "is a folder; give a file name"),
        "plot is a folder": ("--plot", tmp_path / "dir.png", "is a folder; give a file name"),
    }[where]
    if option == "--plot":
        plot = path
    else:
        out = path
    before = sorted(p.name for p in tmp_path.iterdir())
    with pytest.raises(InputError) as e:
        run(recs, mission, out, None, None, None, 3, plot)
    assert str(e.value) == f"{path}: {option}: {message}"
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert blocker.read_text() == "a file, not a folder"


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into any folder")
def test_an_unwritable_plot_folder_writes_nothing(tmp_path: Path) -> None:
    recs, mission = small_inputs(tmp_path)
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(InputError, match=r"--plot: cannot write into .*permission denied"):
            run(recs, mission, tmp_path / "ok.yaml", None, None, None, 3, locked / "p.png")
    finally:
        locked.chmod(0o700)
    assert not (tmp_path / "ok.yaml").exists() and list(locked.iterdir()) == []


def test_tables_and_plot_are_written_together_or_not_at_all(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # the tables' folder turns into a file after the check (another process did it): neither
    # output is replaced, the earlier plot stays as it was (before: the plot was replaced, then
    # writing the tables failed)
    import bnmrta.cli.train as train_module

    recs, mission = small_inputs(tmp_path)
    out, plot = tmp_path / "tables" / "ok.yaml", tmp_path / "p.png"
    plot.write_bytes(b"earlier plot")
    real = train_module.render_log_likelihood

    def render_then_block(*args: object, **kwargs: object) -> bytes:
        data = real(*args, **kwargs)  # type: ignore[arg-type]
        out.parent.write_text("now a file")
        return data

    monkeypatch.setattr(train_module, "render_log_likelihood", render_then_block)
    with pytest.raises(InputError, match="cannot write"):
        run(recs, mission, out, None, None, None, 3, plot)
    assert plot.read_bytes() == b"earlier plot"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.yaml", "p.png", "r.csv", "tables"]


def test_several_sources_and_report_folders(tmp_path: Path,
                                            appendix_records: list[Record]) -> None:
    # Appendix A split over two report folders trains exactly as the whole file does
    mission = write_mission(tmp_path / "ch9.yaml", cpts="expert")
    half = len(appendix_records) // 2
    for name, part in (("run1", appendix_records[:half]), ("run2", appendix_records[half:])):
        append_records(tmp_path / name / "records.sqlite", part, source=name)
    code, text = run([tmp_path / "run1", tmp_path / "run2"], mission, tmp_path / "two.yaml",
                     None, None, None, 3, None)
    assert code == 0 and "on 219 records" in text
    run(APPENDIX, mission, tmp_path / "one.yaml", None, None, None, 3, None)
    two, one = (load_tables(str(tmp_path / f)).to_dict() for f in ("two.yaml", "one.yaml"))
    assert two.pop("name") == "two" and one.pop("name") == "one" and two == one
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError) as e:
        run([tmp_path / "run1", tmp_path / "empty"], mission, tmp_path / "x.yaml", None, None,
            None, 3, None)
    assert str(e.value) == f"{tmp_path / 'empty'}: a folder, but not a report folder (no " \
                           "records.sqlite)"
    assert not (tmp_path / "x.yaml").exists()


def write_attempts(path: Path, missions: int, seed: int = 0) -> Path:
    """A campaign's attempts.parquet of `missions` missions (two policies each), 10 attempts
    per run of two tasks, outcomes at 0.7 whatever the evidence."""
    import json
    import random

    import pandas as pd

    rng = random.Random(seed)
    needs = {"T1": ["driving", "camera"], "T2": ["driving", "arm"]}
    rows = []
    for m in range(missions):
        for policy in ("exact/networks/expert", "exact/cost"):
            for _ in range(10):
                task = rng.choice(list(needs))
                rows.append({"campaign": "c", "cell": "sar", "seed": m, "policy": policy,
                             "task": task, "skills_needed": json.dumps(needs[task]),
                             "a": rng.randrange(3), "b": "ST", "d": rng.uniform(0.5, 14.0),
                             "e": rng.uniform(3.0, 3.9),
                             "skills": json.dumps({s: True for s in needs[task]}),
                             "outcome": rng.random() < 0.7})
    pd.DataFrame(rows).to_parquet(path)
    return path


def test_holdout_trains_with_the_count_that_predicts_held_out_missions_best(
        tmp_path: Path) -> None:
    from bnmrta.learning.em import EMLearner
    from bnmrta.learning.holdout import held_out_curve
    from bnmrta.learning.store import attempts_by_mission, read_attempts_parquet

    attempts = write_attempts(tmp_path / "attempts.parquet", missions=8)
    missions = attempts_by_mission(attempts)
    assert [len(m) for m in missions] == [20] * 8     # both policies' runs of a mission
    tasks = {"T1": ("driving", "camera"), "T2": ("driving", "arm")}
    out, plot = tmp_path / "t.yaml", tmp_path / "ll.png"
    buf = io.StringIO()
    code = train_command(attempts, None, out, None, None, None, 60, plot,
                         console=Console(file=buf, width=200), holdout=4)
    want = held_out_curve(missions, tasks, EMLearner("expert", max_iter=60), folds=4)
    assert code == 0 and 0 < want.best < 60
    assert f"held-out log-likelihood (4 folds of 8 missions): {want.held_out[0]:.2f} with " \
           f"the initial tables, best {want.held_out[want.best]:.2f} after {want.best} " \
           f"updates, {want.held_out[60]:.2f} after 60" in buf.getvalue()
    tables = load_tables(str(out))
    assert tables.meta["iterations"] == want.best
    assert tables.meta["held_out"]["best_updates"] == want.best
    em = EMLearner("expert", tol=None, max_iter=want.best).fit(
        read_attempts_parquet(attempts), tasks)
    for t in tasks:
        np.testing.assert_allclose(tables.f_for(t), em.tables_.f_for(t), rtol=0, atol=1e-12)
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(("folds", "tol", "message"), [
    (1, None, "--holdout: needs at least 2 folds, not 1"),
    (5, None, "--holdout: 4 missions cannot fill 5 folds (a campaign's attempts.parquet gives "
              "one per mission, any other source one)"),
    (2, 1e-3, "--holdout: chooses the number of updates itself; give it without --tol "
              "(--max-iter bounds the search)"),
])
def test_holdout_refusals_write_nothing(tmp_path: Path, folds: int, tol: float | None,
                                        message: str) -> None:
    attempts = write_attempts(tmp_path / "attempts.parquet", missions=4)
    out = tmp_path / "t.yaml"
    with pytest.raises(InputError) as e:
        train_command(attempts, None, out, None, None, tol, None, None,
                      console=Console(file=io.StringIO()), holdout=folds)
    assert str(e.value) == message
    assert not out.exists()
