"""The per-robot knowledge base: WAL, robot and task lists, map, logs, mission records."""

from __future__ import annotations

import contextlib
import random
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import pytest

from bnmrta.core.domain import Box, Robot, Task
from bnmrta.kb import TASK_STATUSES, KnowledgeBase, status_advances


def _robot() -> Robot:
    return Robot(id="R1", skills=("driving", "camera"), battery=3.3, position=(0.0, -10.0))


def test_file_is_sqlite_in_wal_mode_and_readable_by_another_connection(tmp_path: Path) -> None:
    import sqlite3

    kb = KnowledgeBase(tmp_path / "R1.sqlite", "R1")
    assert kb.journal_mode() == "wal"
    kb.put_robot(_robot())
    other = sqlite3.connect(tmp_path / "R1.sqlite")
    assert other.execute("SELECT id FROM robots").fetchall() == [("R1",)]
    other.close()
    kb.close()


def test_temp_dir_kb_cleans_up() -> None:
    kb = KnowledgeBase(robot_id="R2")
    path = kb.path
    assert path.exists()
    kb.close()
    assert not path.exists()


def test_robot_list_keeps_state_apart_from_spec(tmp_path: Path) -> None:
    with KnowledgeBase(tmp_path / "kb.sqlite", "R1") as kb:
        kb.put_robot(_robot())
        kb.update_robot("R1", position=(3.0, 4.0), battery=3.1, failed=True,
                        conditions={"camera": 0.4}, task="T1", set_task=True, seen_at=2.0)
        rec = kb.robot_record("R1")
        assert rec.position == (3.0, 4.0) and rec.task == "T1" and rec.seen_at == 2.0
        r = rec.as_robot()
        assert r.failed and r.battery == 3.1 and r.skill_condition == {"camera": 0.4}
        assert rec.spec.position == (0.0, -10.0)
        kb.update_robot("R1", position=(5.0, 5.0))
        assert kb.robot_record("R1").task == "T1"      # task is kept unless set_task


@pytest.mark.parametrize("where", ["file", "memory"])
def test_a_robot_record_is_a_value(tmp_path: Path, where: str) -> None:
    """Records compare by their fields, are unhashable (their conditions are a dict), and the
    KB gives a new record for each write: the one read before keeps what it said."""
    path = tmp_path / "kb.sqlite" if where == "file" else ":memory:"
    with KnowledgeBase(path, "R1") as kb:
        kb.put_robot(_robot())
        kb.update_robot("R1", conditions={"camera": 0.4})
        rec = kb.robot_record("R1")
        assert kb.robot_record("R1") is rec                      # the same until written
        [listed] = kb.robot_records()
        assert listed == rec and listed.conditions is not rec.conditions
        kb.set_robot_tasks({"R1": "T2"})
        held = kb.robot_record("R1")
        assert held.task == "T2" and rec.task is None and held != rec
        assert (held.position, held.battery, held.conditions) == (
            rec.position, rec.battery, rec.conditions)
        kb.update_robot("R1", position=(1.0, 2.0))
        moved = kb.robot_record("R1")
        assert moved.position == (1.0, 2.0) and held.position == (0.0, -10.0)
        assert moved.task == "T2" and moved.as_robot().position == (1.0, 2.0)
        assert "task='T2'" in repr(moved)
        with pytest.raises(TypeError):
            hash(moved)


def test_robot_tasks_are_the_records_holders_in_robot_order(tmp_path: Path) -> None:
    """What a bid carries of who holds what, read in one query: the same pairs, in the same
    order, as the full robot records give."""
    with KnowledgeBase(tmp_path / "kb.sqlite", "R1") as kb:
        for k in (3, 1, 2, 4):
            kb.put_robot(_robot().model_copy(update={"id": f"R{k}"}))
        kb.set_robot_tasks({"R2": "T7", "R3": "T1", "R1": None})
        kb.update_robot("R4", task="T7", set_task=True)
        assert kb.robot_tasks() == {"R3": "T1", "R2": "T7", "R4": "T7"}
        assert list(kb.robot_tasks().items()) == [
            (r.spec.id, r.task) for r in kb.robot_records() if r.task is not None]


def test_task_status_only_moves_forward(tmp_path: Path) -> None:
    with KnowledgeBase(tmp_path / "kb.sqlite") as kb:
        kb.put_task(Task(id="T1", skills=("driving",), target=(1.0, 1.0)))
        assert kb.set_task_status("T1", "released", 1.0)
        assert kb.set_task_status("T1", "completed", 5.0)
        assert not kb.set_task_status("T1", "released", 6.0)
        rec = kb.task_record("T1")
        assert (rec.status, rec.released_at, rec.completed_at) == ("completed", 1.0, 5.0)
        assert kb.set_task_found("T1", True) and not kb.set_task_found("T1", False)
        assert kb.task_record("T1").found is True


def test_map_adds_only_new_obstacles_and_changes_its_key(tmp_path: Path) -> None:
    with KnowledgeBase(tmp_path / "kb.sqlite") as kb:
        box = Box(min=(0.0, 0.0), max=(2.0, 1.0))
        assert kb.map_key() == ()
        assert kb.add_obstacles([box], "R1", 1.0) == [box]
        assert kb.add_obstacles([box], "R2", 2.0) == []
        assert kb.map_key() == ((0.0, 0.0, 2.0, 1.0),)


@pytest.mark.parametrize("where", ["memory", "file"])
def test_the_obstacle_mirror_lists_what_sqlite_gives_back(tmp_path: Path, where: str) -> None:
    # The obstacles the KB keeps, against its own rows read from SQLite: the same boxes in
    # the same order (found_at, then insertion) with the same doubles, after random additions
    # (repeats, -0.0 and integer coordinates, times that sometimes go back, transactions
    # undone), each read right after the change.
    rng = random.Random(7)
    path = ":memory:" if where == "memory" else tmp_path / "kb.sqlite"

    def plain(kb: KnowledgeBase) -> list[tuple[str, ...]]:
        return [tuple(float(v).hex() for v in r) for r in kb.db.execute(
            "SELECT xmin, ymin, xmax, ymax FROM map_obstacles ORDER BY found_at, rowid")]

    def kept(kb: KnowledgeBase) -> list[tuple[str, ...]]:
        return [tuple(float(v).hex() for v in (*b.min, *b.max)) for b in kb.obstacles()]

    with KnowledgeBase(path, durable=False) as kb:
        t = 0.0
        for _ in range(300):
            boxes = []
            for _ in range(rng.randint(1, 3)):
                x, y = rng.choice([-0.0, 0.0, 1, rng.uniform(-5, 5)]), rng.randint(-3, 3) * 0.5
                boxes.append(Box(min=(x, y), max=(x + rng.choice([1, 0.5]), y + 1.0)))
            t = t + rng.choice([0.0, 0.5, 1.0]) if rng.random() < 0.9 else t - 1.0
            if rng.random() < 0.1:
                with contextlib.suppress(RuntimeError), kb.transaction():
                    kb.add_obstacles(boxes, "R1", t)
                    raise RuntimeError("undone")
            else:
                kb.add_obstacles(boxes, "R1", t)
            assert kept(kb) == plain(kb)
        assert len(kb.obstacles()) > 20


@pytest.mark.parametrize("where", ["memory", "file"])
def test_robot_holdings_are_the_robot_records_ids_and_tasks(tmp_path: Path, where: str) -> None:
    # What the auctioneer's looks over the robot list read, against the records themselves,
    # after random awards, single writes and a robot put again.
    rng = random.Random(3)
    path = ":memory:" if where == "memory" else tmp_path / "kb.sqlite"
    robots = [Robot(id=f"R{i}", skills=("driving",), battery=3.3, position=(i, 0.0))
              for i in (3, 1, 2, 5)]
    with KnowledgeBase(path, durable=False) as kb:
        kb.seed(robots, [Task(id=f"T{j}", skills=("driving",), target=(0.0, j))
                         for j in range(3)])
        for step in range(60):
            tid = rng.choice([None, "T0", "T1", "T2"])
            if step % 3 == 0:
                kb.set_robot_tasks({r.id: rng.choice([None, "T0", "T1"]) for r in robots})
            elif step == 40:
                kb.put_robot(robots[1])
            else:
                kb.update_robot(rng.choice(robots).id, task=tid, set_task=True)
            assert kb.robot_holdings() == [(r.spec.id, r.task) for r in kb.robot_records()]
        assert any(t for _, t in kb.robot_holdings())


def test_rates_allocations_and_attempts_round_trip(tmp_path: Path) -> None:
    with KnowledgeBase(tmp_path / "kb.sqlite") as kb:
        kb.store_rates("1:R1", 0.1, "R3", ["T1", "T3"], [0.662591, 0.028283])
        assert kb.rates("1:R1") == {"R3": {"T1": 0.662591, "T3": 0.028283}}
        kb.store_allocation("1:R1", 0.1, "task release", {"T1": ["R3"]})
        assert kb.allocations() == [("1:R1", 0.1, "task release", {"T1": ["R3"]})]
        kb.store_attempt("R3", "T1", 0.1, 7.2, True, {"a": 0, "d": 7.07, "e": 3.2})
        (a,) = kb.attempts()
        assert a["success"] and a["evidence"]["d"] == 7.07


def test_transaction_commits_once_and_rolls_back_on_error(tmp_path: Path) -> None:
    import pytest

    kb = KnowledgeBase(tmp_path / "R1.sqlite", "R1")
    kb.put_robot(_robot())
    kb.put_task(Task(id="T1", skills=("driving", "camera"), target=(1.0, 1.0)))
    with kb.transaction():
        kb.update_robot("R1", task="T1", set_task=True)
        with kb.transaction():                 # joins the outer one
            kb.set_holders({"T1": ["R1"]})
        assert kb.db.in_transaction
    assert not kb.db.in_transaction
    assert kb.robot_record("R1").task == "T1" and kb.task_record("T1").holders == ("R1",)
    with pytest.raises(RuntimeError), kb.transaction():
        kb.update_robot("R1", task=None, set_task=True)
        kb.set_task_status("T1", "released", 1.0)
        raise RuntimeError("handler failed")
    assert kb.robot_record("R1").task == "T1"
    assert kb.task_state("T1")[0] == "pending"   # the status mirror was rolled back too
    kb.close()


# ------------------------------------------------------------------ run-time requests
def test_a_task_added_at_run_time_is_a_row_with_its_request(tmp_path: Path) -> None:
    from bnmrta.core.domain import Priority

    with KnowledgeBase(tmp_path / "kb.sqlite") as kb:
        kb.seed([_robot()], [Task(id="T1", skills=("driving",), target=(1.0, 1.0))])
        t9 = Task(id="T9", skills=("driving",), target=(4.0, 2.0), priority=Priority.LOW)
        assert kb.add_task(t9, "add-9") and not kb.add_task(t9, "again")
        assert kb.task("T9") == t9 and kb.task_state("T9") == ("pending", None)
        rec = kb.task_record("T9")
        assert (rec.added, rec.rev) == ("add-9", None) and kb.task_record("T1").added is None
        assert [r.task.id for r in kb.task_records()] == ["T1", "T9"]
        with pytest.raises(KeyError):
            kb.task("T7")


def test_cancelled_is_final_and_completed_is_not_overridden(tmp_path: Path) -> None:
    with KnowledgeBase(tmp_path / "kb.sqlite") as kb:
        for tid in ("T1", "T2"):
            kb.put_task(Task(id=tid, skills=("driving",), target=(1.0, 1.0)))
        assert kb.set_task_status("T1", "released", 1.0)
        assert kb.set_task_status("T1", "cancelled", 2.0)
        for later in ("released", "completed", "cancelled"):
            assert not kb.set_task_status("T1", later, 3.0)
        assert kb.task_state("T1")[0] == "cancelled"
        assert kb.set_task_status("T2", "completed", 4.0)
        assert not kb.set_task_status("T2", "cancelled", 5.0)    # too late: it was done
        row = kb.db.execute("SELECT cancelled_at FROM tasks WHERE id = 'T1'").fetchone()
        assert row == (2.0,)
    assert [status_advances(a, b) for a, b in (("pending", "released"), ("pending", "cancelled"),
                                               ("released", "pending"))] == [True, True, False]


def test_a_priority_change_keeps_the_latest_stamp(tmp_path: Path) -> None:
    from bnmrta.core.domain import Priority

    with KnowledgeBase(tmp_path / "kb.sqlite") as kb:
        kb.put_task(Task(id="T1", skills=("driving",), target=(1.0, 1.0)))
        assert kb.set_task_priority("T1", Priority.LOW, (5.0, "b"))
        assert not kb.set_task_priority("T1", Priority.HIGH, (4.0, "z"))   # issued earlier
        assert not kb.set_task_priority("T1", Priority.HIGH, (5.0, "a"))   # same time, id
        assert kb.set_task_priority("T1", Priority.HIGH, (5.0, "c"))
        assert kb.task("T1").priority is Priority.HIGH
        assert kb.task_record("T1").rev == (5.0, "c")
    with KnowledgeBase(tmp_path / "kb.sqlite") as again:     # kept in the file
        assert again.task("T1").priority is Priority.HIGH


def test_requests_are_kept_once_with_what_the_robot_made_of_them(tmp_path: Path) -> None:
    with KnowledgeBase(tmp_path / "kb.sqlite") as kb:
        doc = {"op": "cancel_task", "task": "T9", "id": "c9"}
        assert kb.record_request("c9", 1.0, "cancel_task", doc, 0.9, "deferred", "task", "?")
        assert not kb.record_request("c9", 2.0, "cancel_task", doc, 0.9, "applied")
        assert kb.request_status("c9") == ("deferred", "task", "?")
        assert kb.request_status("nope") is None
        kb.set_request_status("c9", "applied")
        assert [(r["id"], r["status"], r["doc"]) for r in kb.requests()] == [
            ("c9", "applied", doc)]
        assert kb.requests("deferred") == []


def test_out_of_service_flag_and_a_knowledge_base_written_before_it(tmp_path: Path) -> None:
    import sqlite3

    with KnowledgeBase(tmp_path / "kb.sqlite", "R1") as kb:
        kb.put_robot(_robot())
        assert not kb.robot_record("R1").out_of_service
        kb.update_robot("R1", out_of_service=True)
        assert kb.robot_record("R1").out_of_service
        kb.update_robot("R1", battery=3.0)                    # kept unless given
        assert kb.robot_record("R1").out_of_service
    old = tmp_path / "old.sqlite"                             # the schema before requests
    db = sqlite3.connect(old)
    db.executescript(
        "CREATE TABLE robots (id TEXT PRIMARY KEY, spec TEXT NOT NULL, x REAL, y REAL, "
        "battery REAL, failed INTEGER NOT NULL DEFAULT 0, conditions TEXT NOT NULL DEFAULT "
        "'{}', task TEXT, seen_at REAL, ord INTEGER NOT NULL);"
        "CREATE TABLE tasks (id TEXT PRIMARY KEY, spec TEXT NOT NULL, status TEXT NOT NULL, "
        "released_at REAL, completed_at REAL, found INTEGER, holders TEXT NOT NULL DEFAULT "
        "'[]', ord INTEGER NOT NULL);")
    db.execute("INSERT INTO tasks VALUES ('T1', ?, 'released', 1.0, NULL, NULL, '[]', 0)",
               (Task(id="T1", skills=("driving",), target=(1.0, 1.0)).model_dump_json(),))
    db.commit()
    db.close()
    with KnowledgeBase(old, "R1") as kb:
        kb.put_robot(_robot())
        assert kb.task_record("T1").status == "released" and kb.task_record("T1").added is None
        assert not kb.robot_record("R1").out_of_service


def test_kept_rows_and_meta_follow_every_write_and_a_rollback(tmp_path: Path) -> None:
    # The KB keeps the robot records and meta values it read; each write must show at once,
    # and a rolled-back transaction must not leave its values behind. Checked against a second
    # connection reading the file itself.
    import sqlite3

    kb = KnowledgeBase(tmp_path / "R1.sqlite", "R1")
    kb.seed([_robot(), _robot().model_copy(update={"id": "R2"})], [])
    other = sqlite3.connect(tmp_path / "R1.sqlite")

    def on_file(rid: str) -> tuple[float, float, str | None]:
        row = other.execute("SELECT battery, x, task FROM robots WHERE id = ?", (rid,)).fetchone()
        return float(row[0]), float(row[1]), row[2]

    for rid in ("R1", "R2"):
        kb.robot_record(rid)                       # read (and kept) before each write
    kb.update_robot("R1", battery=3.0, position=(7.0, 1.0))
    kb.set_robot_tasks({"R2": "T9"})
    for rid in ("R1", "R2"):
        rec = kb.robot_record(rid)
        assert (rec.battery, rec.position[0], rec.task) == on_file(rid)
    assert kb.robot_record("R1") is kb.robot_record("R1")     # kept until written
    kb.set_meta("award_key", [1, "R1"])
    assert kb.get_meta("award_key") == [1, "R1"] and kb.get_meta("nothing", 5) == 5
    with pytest.raises(RuntimeError), kb.transaction():
        kb.update_robot("R1", battery=2.5)
        kb.set_meta("award_key", [2, "R2"])
        assert kb.robot_record("R1").battery == 2.5 and kb.get_meta("award_key") == [2, "R2"]
        raise RuntimeError("handler failed")
    assert kb.robot_record("R1").battery == 3.0 == on_file("R1")[0]
    assert kb.get_meta("award_key") == [1, "R1"]
    kb.put_robot(_robot())                          # a new spec row replaces the state
    assert kb.robot_record("R1").battery == 3.3 == on_file("R1")[0]
    other.close()
    kb.close()


def test_a_kept_row_written_through_is_the_row_read_back(tmp_path: Path) -> None:
    """Pose, battery, failure, task, seen time and service flag are written through the kept
    record (a robot's agents read its row between every two writes): after each write it
    equals the record another knowledge base reads from the same file."""
    kb = KnowledgeBase(tmp_path / "R1.sqlite", "R1", durable=False)
    kb.seed([_robot()], [])
    writes: list[dict[str, object]] = [
        {"position": (3, 4.5)}, {"battery": 3}, {"failed": True}, {"seen_at": 7},
        {"task": "T2", "set_task": True}, {"task": None, "set_task": True},
        {"out_of_service": True}, {"conditions": {"camera": 0.25, "driving": 0.5}},
        {"position": (1.0, 2.0), "battery": 2.9, "failed": False, "seen_at": 8.5}]
    for w in writes:
        kept = kb.robot_record("R1")
        kb.update_robot("R1", **w)  # type: ignore[arg-type]
        assert kb.robot_record("R1") is not kept
        with KnowledgeBase(tmp_path / "R1.sqlite") as fresh:
            assert kb.robot_record("R1") == fresh.robot_record("R1"), w
    kb.close()


def test_an_in_memory_kb_keeps_every_observation_in_order() -> None:
    """An in-memory KB writes its observation rows when it reads them; a transaction that
    rolls back takes the rows stored inside it, never those stored before."""
    kb = KnowledgeBase(":memory:", "R1", durable=False)
    kb.store_observation(1.0, "range", None, {"boxes": [[[0, 0], [1, 1]]]})
    kb.store_observation(2.0, "photo", "T1", {"target_visible": True})
    with pytest.raises(RuntimeError), kb.transaction():
        kb.store_observation(3.0, "photo", "T2", {"target_visible": False})
        raise RuntimeError("handler failed")
    with kb.transaction():
        kb.store_observation(4.0, "photo", "T3", {"target_visible": False})
    kb.store_observation(5.0, "detection", "T1", {"found": True})
    assert kb.observations() == [(1.0, "range", None, {"boxes": [[[0, 0], [1, 1]]]}),
                                 (2.0, "photo", "T1", {"target_visible": True}),
                                 (4.0, "photo", "T3", {"target_visible": False}),
                                 (5.0, "detection", "T1", {"found": True})]
    kb.store_observation(6.0, "photo", "T4", {"target_visible": True})
    assert [o[2] for o in kb.observations("photo")] == ["T1", "T3", "T4"]
    kb.close()


def test_an_in_memory_kb_writes_an_observations_json_as_a_file_kb_does(tmp_path: Path) -> None:
    """In memory the text is made when the row reaches SQLite: the same sorted JSON a file KB
    writes at once, and reads (before and after the rows reach SQLite) give fresh copies."""
    memory = KnowledgeBase(":memory:", "R1", durable=False)
    file = KnowledgeBase(tmp_path / "R1.sqlite", "R1")
    rows = [(1.5, "range", None, {"boxes": [[[0.1, 2.0], [1.25, 3.0]]]}),
            (2.0, "condition", None, {"failed": False, "conditions": {"z": 0.3, "a": 1e-17}}),
            (2.5, "photo", "T1", {"target_visible": True, "point": [1.0, -0.0]})]
    for t, kind, task, data in rows:
        memory.store_observation(t, kind, task, data)
        file.store_observation(t, kind, task, data)
    first = memory.observations()
    first[0][3]["boxes"].clear()                    # a caller changing what it was given
    assert memory.observations() == file.observations() == rows
    q = "SELECT t, kind, task, data FROM observations ORDER BY rowid"
    assert memory.db.execute(q).fetchall() == file.db.execute(q).fetchall()
    assert memory.observations("photo") == [rows[2]]
    memory.close()
    file.close()


def test_meta_values_are_fresh_copies_and_plain_ones_follow_every_write(tmp_path: Path) -> None:
    kb = KnowledgeBase(tmp_path / "R1.sqlite", "R1")
    kb.set_meta("leaders", {"A": "R1"})
    kb.get_meta("leaders")["A"] = "R9"              # a caller changing what it was given
    assert kb.get_meta("leaders") == {"A": "R1"}
    for value in ("R2", 3, 2.5, True, None, "R3"):
        kb.set_meta("coordinator", value)
        assert kb.get_meta("coordinator", "none") == value
    with pytest.raises(RuntimeError), kb.transaction():
        kb.set_meta("coordinator", "R4")
        assert kb.get_meta("coordinator") == "R4"
        raise RuntimeError("handler failed")
    assert kb.get_meta("coordinator") == "R3" and kb.get_meta("absent", 7) == 7
    kb.close()
    with KnowledgeBase(tmp_path / "R1.sqlite") as again:
        assert again.get_meta("coordinator") == "R3"


# ------------------------------------------------------------------ memory mode = file mode
#: the methods that change a knowledge base (recorded from missions and replayed)
WRITES = ("set_meta", "put_robot", "update_robot", "set_robot_tasks", "seed", "put_task",
          "add_task", "set_task_priority", "set_task_status", "set_task_found", "set_holders",
          "record_request", "set_request_status", "add_obstacles", "log_pose", "store_rates",
          "store_allocation", "store_observation", "store_attempt")

Step = tuple[Any, ...]     # ("call", name, args, kwargs) or ("txn", [steps], committed)


def _record(monkeypatch: pytest.MonkeyPatch, run: Callable[[], object]) -> list[list[Step]]:
    """Run a mission (its KBs in memory), recording every write each KB was given by its
    agents, with the transactions around them, in order (a KB's own inner calls left out)."""
    logs: dict[KnowledgeBase, list[list[Step]]] = {}
    depth = [0]

    def log(kb: KnowledgeBase) -> list[Step]:
        return logs.setdefault(kb, [[]])[-1]

    def recording(name: str) -> Callable[..., Any]:
        orig = getattr(KnowledgeBase, name)

        def call(self: KnowledgeBase, *args: Any, **kwargs: Any) -> Any:
            if depth[0] == 0:
                log(self).append(("call", name, args, kwargs))
            depth[0] += 1
            try:
                return orig(self, *args, **kwargs)
            finally:
                depth[0] -= 1
        return call

    orig_txn = KnowledgeBase.transaction

    @contextlib.contextmanager
    def transaction(self: KnowledgeBase) -> Iterator[None]:
        if depth[0]:
            with orig_txn(self):
                yield
            return
        inner: list[Step] = []
        log(self).append(("txn", inner, False))
        logs[self].append(inner)
        try:
            with orig_txn(self):
                yield
            committed = True
        except BaseException:
            committed = False
            raise
        finally:
            logs[self].pop()
            outer = log(self)
            outer[-1] = ("txn", inner, committed)

    for name in WRITES:
        monkeypatch.setattr(KnowledgeBase, name, recording(name))
    monkeypatch.setattr(KnowledgeBase, "transaction", transaction)
    run()
    monkeypatch.undo()
    return [stack[0] for kb, stack in logs.items() if kb.robot_id]


def _mirror_reads(kb: KnowledgeBase, meta_keys: Iterable[str]) -> dict[str, Any]:
    """What a KB answers from the robot and task lists and the meta values."""
    robots, tasks = kb.robot_ids(), [r.task.id for r in kb.task_records()]
    return {
        "meta": {k: kb.get_meta(k, "absent") for k in meta_keys},
        "robot_ids": robots, "robot_records": kb.robot_records(),
        "robot_record": [kb.robot_record(r) for r in robots],
        "robot": [kb.robot(r) for r in robots],
        "robot_tasks": list(kb.robot_tasks().items()), "out_of_service": kb.out_of_service(),
        "task_records": kb.task_records(),
        "by_status": [kb.task_records(s) for s in (*TASK_STATUSES, ("released", "pending"))],
        "task_record": [kb.task_record(t) for t in tasks],
        "task": [kb.task(t) for t in tasks], "task_states": list(kb.task_states().items()),
        "task_state": [kb.task_state(t) for t in tasks],
        "obstacles": kb.obstacles(), "map_key": kb.map_key(), "map_version": kb.map_version}


def _all_reads(kb: KnowledgeBase, meta_keys: Iterable[str],
               processes: Iterable[str]) -> dict[str, Any]:
    """Everything a KB answers, the logs included."""
    reqs = kb.requests()
    return {**_mirror_reads(kb, meta_keys), "requests": reqs,
            "request_status": [kb.request_status(r["id"]) for r in reqs],
            "by_request_status": [kb.requests(s) for s in ("applied", "deferred", "refused")],
            "rates": {p: kb.rates(p) for p in processes}, "allocations": kb.allocations(),
            "observations": kb.observations(),
            "by_kind": [kb.observations(k) for k in ("range", "photo", "detection")],
            "attempts": kb.attempts()}


def _tables(kb: KnowledgeBase) -> dict[str, list[tuple[Any, ...]]]:
    """Every row of every table as SQLite holds it (meta by key: a value rewritten in place
    or replaced has another rowid)."""
    out = {}
    for (table,) in kb.db.execute("SELECT name FROM sqlite_master WHERE type = 'table'"):
        order = "key" if table == "meta" else "rowid"
        out[table] = kb.db.execute(f"SELECT * FROM {table} ORDER BY {order}").fetchall()
    return out


def _replay(steps: list[Step], kbs: tuple[KnowledgeBase, KnowledgeBase],
            seen: dict[str, set[str]], count: list[int]) -> None:
    """Give both KBs the same writes, comparing what each write returns and, after every
    write, what every read answers (the logs and, if asked, the tables every 25th write).
    Every third transaction is first played and rolled back (an agent's handler failing),
    then played again as it was."""
    for step in steps:
        if step[0] == "call":
            _, name, args, kwargs = step
            if name == "set_meta":
                seen["meta"].add(args[0])
            if name == "store_rates":
                seen["processes"].add(args[0])
            got = [getattr(kb, name)(*args, **kwargs) for kb in kbs]
            assert got[0] == got[1], (name, args)
        else:
            _, inner, committed = step
            count[0] += 1
            for undo in ((True, False) if count[0] % 3 == 0 else (False,)) if committed \
                    else (True,):
                cms = [kb.transaction() for kb in kbs]
                for cm in cms:
                    cm.__enter__()
                _replay(inner, kbs, seen, count)
                err = RuntimeError("handler failed")
                for cm in cms:
                    cm.__exit__(*((RuntimeError, err, None) if undo else (None, None, None)))
        count[1] += 1
        memory, file = kbs
        if count[1] % 25 == 0:
            assert _all_reads(memory, seen["meta"], seen["processes"]) == _all_reads(
                file, seen["meta"], seen["processes"])
            if seen["dump"] and not memory._in_transaction:
                assert _tables(memory) == _tables(file)
        else:
            assert _mirror_reads(memory, seen["meta"]) == _mirror_reads(file, seen["meta"])


def _memory_answers_as_the_file(kb_logs: list[list[Step]], tmp_path: Path) -> int:
    writes = 0
    for i, steps in enumerate(kb_logs):
        rid = f"R{i}"
        path = tmp_path / f"{i}.sqlite"
        memory, file = KnowledgeBase(":memory:", rid), KnowledgeBase(path, rid, durable=False)
        # the tables of every other KB are compared during the replay too (which writes all
        # that waits to SQLite), the others' only at the end
        seen: dict[str, set[str]] = {"meta": {"robot_id", "never_set"}, "processes": set(),
                                     "dump": {"yes"} if i % 2 else set()}
        count = [0, 0]
        _replay(steps, (memory, file), seen, count)
        writes += count[1]
        assert _all_reads(memory, seen["meta"], seen["processes"]) == _all_reads(
            file, seen["meta"], seen["processes"])
        assert _tables(memory) == _tables(file)
        file.close()
        with KnowledgeBase(path) as again:          # what the file kept, read afresh
            kept, live = (_all_reads(kb, seen["meta"], seen["processes"]) for kb in (again, memory))
            assert kept.pop("map_version") == 0     # it counts one object's changes
            live.pop("map_version")
            assert kept == live
        memory.close()
    return writes


def test_an_in_memory_kb_answers_as_a_file_after_a_campaign_workers_mission(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """The writes the six robots of Chapter 9 gave their knowledge bases in a campaign worker
    (`run_policy`), replayed into an in-memory and a file KB: every read answers the same
    after every write, inside and after transactions, rolled back or not, the tables hold the
    same rows, and the file reopened answers the same again."""
    from bnmrta.evaluation.runs import run_policy
    from bnmrta.io.mission_file import load_mission
    from bnmrta.io.tables_file import mission_tables

    m = load_mission(Path(__file__).parent.parent / "missions" / "ch9_search_and_rescue.yaml")
    logs = _record(monkeypatch, lambda: run_policy(m, mission_tables(m), max_processes=60))
    assert len(logs) == 6
    names = {s[1] for steps in logs for s in _flat(steps)}
    assert {"seed", "update_robot", "set_meta", "set_task_status", "set_holders",
            "store_observation", "store_rates", "store_attempt"} <= names
    assert _memory_answers_as_the_file(logs, tmp_path) > 1000


def test_an_in_memory_kb_answers_as_a_file_after_a_mission_of_requests(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """The same for a distributed mission where tasks are added, cancelled and re-prioritised
    and a robot goes out of service and comes back (run-time requests)."""
    from bnmrta.kb import MEMORY
    from bnmrta.mission import run_mission
    from tests.mission.test_requests import team

    tasks = [{"id": "T1", "skills": ["driving"], "target": [0, 25], "priority": "high"},
             {"id": "T2", "skills": ["driving", "arm"], "target": [-10, -20], "release": "t=6"}]
    reqs = [{"at": 3, "op": "add_task", "id": "add-9",
             "task": {"id": "T9", "skills": ["driving"], "target": [-20, -5]}},
            {"at": 4, "op": "set_priority", "task": "T2", "priority": "low"},
            {"at": 5, "op": "cancel_task", "task": "T1"},
            {"at": 2, "op": "robot_out", "robot": "R3"}, {"at": 9, "op": "robot_in", "robot": "R3"}]
    logs = _record(monkeypatch, lambda: run_mission(team("distributed", tasks, reqs), seed=0,
                                                    kb_dir=MEMORY))
    names = {s[1] for steps in logs for s in _flat(steps)}
    assert {"add_task", "set_task_priority", "record_request"} <= names
    assert _memory_answers_as_the_file(logs, tmp_path) > 200


def _flat(steps: list[Step]) -> Iterator[Step]:
    for s in steps:
        if s[0] == "txn":
            yield from _flat(s[1])
        else:
            yield s


def test_an_award_writes_only_what_changes_and_the_file_holds_the_whole_allocation(
        tmp_path: Path) -> None:
    """`set_robot_tasks` and `set_holders` skip rows that already hold the value (a live
    award's few statements); after writes, a rollback and a replaced robot, another connection
    reading the file sees every robot's task and every task's holders as written."""
    import sqlite3

    kb = KnowledgeBase(tmp_path / "R1.sqlite", "R1")
    kb.seed([_robot().model_copy(update={"id": f"R{k}"}) for k in (1, 2, 3)],
            [Task(id=t, skills=("driving",), target=(1.0, 1.0)) for t in ("T1", "T2")])
    other = sqlite3.connect(tmp_path / "R1.sqlite")

    def on_file() -> tuple[list[tuple[str, str | None]], list[tuple[str, str]]]:
        return (other.execute("SELECT id, task FROM robots ORDER BY id").fetchall(),
                other.execute("SELECT id, holders FROM tasks ORDER BY id").fetchall())

    with kb.transaction():
        kb.set_meta_values({"award_key": [1, 0, "R1"], "award": {"task": "T1"}})
        kb.set_robot_tasks({"R1": "T1", "R2": "T1", "R3": None, "R9": "T2"})
        kb.set_holders({"T1": ["R1", "R2"], "T2": [], "T9": ["R3"]})
    assert on_file() == ([("R1", "T1"), ("R2", "T1"), ("R3", None)],
                         [("T1", '["R1", "R2"]'), ("T2", "[]")])
    kb.update_robot("R2", task="T2", set_task=True)
    kb.set_robot_tasks({"R1": "T1", "R2": "T1"})              # R2's task changed since
    with pytest.raises(RuntimeError), kb.transaction():
        kb.set_robot_tasks({"R3": "T2"})
        kb.set_holders({"T2": ["R3"]})
        raise RuntimeError("handler failed")
    kb.set_robot_tasks({"R3": "T2"})                          # undone: written again
    kb.set_holders({"T2": ["R3"], "T1": ["R1", "R2"]})
    kb.put_robot(_robot().model_copy(update={"id": "R1"}))   # its row starts afresh
    kb.set_robot_tasks({"R1": "T1"})
    assert on_file() == ([("R1", "T1"), ("R2", "T1"), ("R3", "T2")],
                         [("T1", '["R1", "R2"]'), ("T2", '["R3"]')])
    assert [(r.task.id, r.holders) for r in kb.task_records()] == [
        ("T1", ("R1", "R2")), ("T2", ("R3",))]
    assert kb.get_meta("award_key") == [1, 0, "R1"] and kb.get_meta("award") == {"task": "T1"}
    other.close()
    kb.close()
