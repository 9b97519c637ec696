"""A robot's knowledge base (Sec. 7.1): one SQLite file in WAL mode per robot.

Agents of one robot share what they know through it rather than through each other: the map
(known and sensed obstacles), the task list, the robot list (with poses, batteries, conditions
and held tasks), the success rates it computed or collected, the allocations it took part in,
raw observations, and the mission records (every attempt at a task: the evidence at its start and
its outcome), which become training records for `bnmrta train`. WAL lets a reader (a report, a
live agent in another process) read while the robot writes.

An operator changes a running mission with requests (`bnmrta.mission.requests`): each one the
robot took in is kept (`requests`, so a duplicate or a replay is recognised), a task added at
run time is a task row with the request that added it, a cancelled task has the status
`cancelled`, which nothing undoes, a priority change rewrites the task's spec with the stamp of
the request (the latest stamp wins), and a robot out of service has its `out_of_service` flag.

Values that are structured (a robot's or task's spec, a rate row) are stored as JSON text, so the
file is readable with any SQLite client.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import itertools
import json
import math
import operator
import re
import sqlite3
import tempfile
import threading
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from bnmrta.core.domain import Box, Point, Priority, Robot, Task

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS robots (
    id TEXT PRIMARY KEY, spec TEXT NOT NULL, x REAL, y REAL, battery REAL,
    failed INTEGER NOT NULL DEFAULT 0, conditions TEXT NOT NULL DEFAULT '{}',
    task TEXT, seen_at REAL, ord INTEGER NOT NULL,
    out_of_service INTEGER NOT NULL DEFAULT 0);
CREATE TABLE IF NOT EXISTS tasks (
    id TEXT PRIMARY KEY, spec TEXT NOT NULL, status TEXT NOT NULL,
    released_at REAL, completed_at REAL, found INTEGER, holders TEXT NOT NULL DEFAULT '[]',
    ord INTEGER NOT NULL, added TEXT, rev TEXT, cancelled_at REAL);
CREATE TABLE IF NOT EXISTS requests (
    id TEXT PRIMARY KEY, t REAL NOT NULL, op TEXT NOT NULL, doc TEXT NOT NULL,
    issued REAL, status TEXT NOT NULL, field TEXT, message TEXT NOT NULL DEFAULT '');
CREATE TABLE IF NOT EXISTS map_obstacles (
    xmin REAL, ymin REAL, xmax REAL, ymax REAL, source TEXT, found_at REAL,
    PRIMARY KEY (xmin, ymin, xmax, ymax));
CREATE TABLE IF NOT EXISTS poses (t REAL, robot TEXT, x REAL, y REAL);
CREATE TABLE IF NOT EXISTS success_rates (
    process TEXT, t REAL, robot TEXT, tasks TEXT NOT NULL, rates TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS allocations (
    process TEXT PRIMARY KEY, t REAL, trigger TEXT, assignments TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS observations (t REAL, kind TEXT, task TEXT, data TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS attempts (
    robot TEXT, task TEXT, started REAL, ended REAL, outcome INTEGER, evidence TEXT NOT NULL);
"""

#: the path of a knowledge base kept in memory (a campaign's runs: nothing of them is kept)
MEMORY = ":memory:"

#: Task statuses: fusion moves a task from pending to released to one of the two final ones,
#: completed or cancelled, and never out of a final one.
TASK_STATUSES = ("pending", "released", "completed", "cancelled")
FINAL_STATUSES = ("completed", "cancelled")

#: columns added since the first schema, for knowledge bases written before them
_ADDED_COLUMNS = {"robots": {"out_of_service": "INTEGER NOT NULL DEFAULT 0"},
                  "tasks": {"added": "TEXT", "rev": "TEXT", "cancelled_at": "REAL"}}


def status_advances(current: str, new: str) -> bool:
    """Does fusing `new` into a task whose status is `current` move it forward?

    >>> status_advances("released", "cancelled"), status_advances("cancelled", "released")
    (True, False)
    >>> status_advances("completed", "cancelled"), status_advances("cancelled", "completed")
    (False, False)
    """
    if current in FINAL_STATUSES or new == current:
        return False
    return new in FINAL_STATUSES or TASK_STATUSES.index(new) > TASK_STATUSES.index(current)


@dataclass(frozen=True)
class TaskRecord:
    """One row of the task list."""

    task: Task
    status: str
    released_at: float | None
    completed_at: float | None
    found: bool | None
    holders: tuple[str, ...]
    #: the request that added the task at run time (None: a task of the mission file)
    added: str | None = None
    #: the stamp (issue time, request id) of the last priority change, if any
    rev: tuple[float, str] | None = None


class RobotRecord:
    """One row of the robot list: the static spec and what is known of the robot now.

    Immutable: the KB makes a new record for every write of the row. Its fields are `Final`
    (mypy rejects rebinding one; the compiled build refuses it at run time). A plain class,
    not a frozen dataclass: the KB makes one for every pose and battery written (about 1,500
    in a quick mission), and a frozen dataclass sets each field through `object.__setattr__`
    in a generated `__init__` that even the compiled build runs as Python.
    """

    __slots__ = ("_robot", "battery", "conditions", "failed", "out_of_service", "position",
                 "seen_at", "spec", "task")

    def __init__(self, spec: Robot, position: Point, battery: float, failed: bool,
                 conditions: dict[str, float], task: str | None, seen_at: float | None,
                 out_of_service: bool = False) -> None:
        self.spec: Final[Robot] = spec
        self.position: Final[Point] = position
        self.battery: Final[float] = battery
        self.failed: Final[bool] = failed
        self.conditions: Final[dict[str, float]] = conditions
        self.task: Final[str | None] = task
        self.seen_at: Final[float | None] = seen_at
        self.out_of_service: Final[bool] = out_of_service
        #: `as_robot`'s answer, once asked
        self._robot: Robot | None = None

    def _fields(self) -> tuple[object, ...]:
        return (self.spec, self.position, self.battery, self.failed, self.conditions,
                self.task, self.seen_at, self.out_of_service)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, RobotRecord):
            return NotImplemented
        return self._fields() == other._fields()

    def __repr__(self) -> str:
        return (f"RobotRecord(spec={self.spec!r}, position={self.position!r}, "
                f"battery={self.battery!r}, failed={self.failed!r}, "
                f"conditions={self.conditions!r}, task={self.task!r}, "
                f"seen_at={self.seen_at!r}, out_of_service={self.out_of_service!r})")

    def with_task(self, task: str | None) -> RobotRecord:
        """The same row holding `task`."""
        return RobotRecord(self.spec, self.position, self.battery, self.failed, self.conditions,
                           task, self.seen_at, self.out_of_service)

    def fresh(self) -> RobotRecord:
        """The same row with a `conditions` dict of its own (what a query of the file gives)."""
        return RobotRecord(self.spec, self.position, self.battery, self.failed,
                           dict(self.conditions), self.task, self.seen_at, self.out_of_service)

    def as_robot(self) -> Robot:
        """The robot as the task networks see it now (pose, battery, conditions, failure),
        made once per record (a record and a `Robot` are immutable, and the KB returns the
        same record until the row is written: every bid and check reads it)."""
        robot = self._robot
        if robot is None:
            cond = {**self.spec.skill_condition, **self.conditions}
            robot = self._robot = self.spec.model_copy(update={
                "position": self.position, "battery": self.battery, "failed": self.failed,
                "skill_condition": cond})
        return robot


class KnowledgeBase:
    """One robot's SQLite knowledge base. `path` None puts the file in a fresh temp dir;
    `durable=False` (simulation) skips syncing the WAL to disk; ``":memory:"`` keeps it in
    memory (a campaign's runs).

    It is its file's only writer, so it mirrors what its agents read most (task states, the
    robot rows written through, meta values, the map's keys) and reads the file only once.

    A file takes every write at once (data once accepted is never lost). An in-memory KB has
    no reader but this object, so its writes wait in Python and reach SQLite together when a
    method needs SQL to answer (write-behind): a robot's row and a meta value keep only their
    last write, the other statements their order; a transaction begins in SQLite only if it
    has to write there, and a rollback puts back what was waiting when it began."""

    def __init__(self, path: str | Path | None = None, robot_id: str = "", *,
                 durable: bool = True) -> None:
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        if path is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="bnmrta-kb-")
            path = Path(self._tmp.name) / f"{robot_id or 'kb'}.sqlite"
        self.path = Path(path)
        self.robot_id = robot_id
        self._memory = str(path) == MEMORY
        if self._memory:
            self._sql = _memory_db()
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._sql = sqlite3.connect(str(self.path), isolation_level=None,
                                        check_same_thread=False)
            self._sql.execute("PRAGMA journal_mode=WAL")
            # a simulated robot's KB need not survive a power cut; a real robot's should
            self._sql.execute(f"PRAGMA synchronous={'NORMAL' if durable else 'OFF'}")
            self._sql.executescript(SCHEMA)
            self._add_columns()
        self._map_version = 0
        # a new in-memory database is empty: its mirrors start complete
        self._obstacles: list[Box] | None = [] if self._memory else None
        self._obstacles_found = -math.inf      # the mirror's latest found_at
        self._map_keys: set[tuple[float, ...]] | None = set() if self._memory else None
        # this object is the KB's only writer: it mirrors (status, found) of every task, and
        # every task's spec
        self._states: dict[str, tuple[str, bool | None]] | None = {} if self._memory else None
        self._specs: dict[str, Task] | None = {} if self._memory else None
        # ... and it keeps the rows of the robot list and the meta values it read, writing a
        # kept row through (an agent reads its own robot's row every few ticks)
        self._robot_rows: dict[str, RobotRecord] = {}
        # in memory, every robot's row and every task's record are kept (in the robot and the
        # task order), so no read of the two lists waits for SQLite
        self._robots_complete = self._memory
        self._task_rows: dict[str, TaskRecord] | None = {} if self._memory else None
        # ... and every robot's held task and every task's holders (as JSON), to write only
        # what an award changes
        self._held: dict[str, str | None] | None = {} if self._memory else None
        self._holders: dict[str, str] | None = {} if self._memory else None
        self._meta: dict[str, str | None] = {}
        self._meta_plain: dict[str, str | int | float | None] = {}
        self._meta_complete = self._memory     # every meta key is in the two dicts above
        # write-behind (in memory only): the columns written to each robot's row, the meta
        # values written (JSON text, or a plain value encoded when written to SQLite), and
        # every other statement, in order for each table
        self._robot_dirty: dict[str, dict[str, Any]] = {}
        self._meta_dirty: dict[str, tuple[str | None, Any]] = {}
        self._queued: dict[str, list[tuple[str, tuple[Any, ...]]]] = {}   # by table
        # in memory, the observation rows (the most frequent writes) stay in Python until a
        # query of one's own (`db`) needs them in SQLite
        self._observed_in_sql = not self._memory
        self._in_transaction = False    # inside `transaction()`
        self._begun = False             # ... and its SQLite transaction begun
        if robot_id:
            self.set_meta("robot_id", robot_id)

    def _add_columns(self) -> None:
        for table, cols in _ADDED_COLUMNS.items():
            have = {r[1] for r in self._sql.execute(f"PRAGMA table_info({table})")}
            for col, decl in cols.items():
                if col not in have:
                    self._sql.execute(f"ALTER TABLE {table} ADD COLUMN {col} {decl}")

    # ------------------------------------------------------------------ write-behind
    @property
    def db(self) -> sqlite3.Connection:
        """The SQLite connection with every waiting write applied (for a query of one's own)."""
        self._observed_in_sql = True
        return self._writing(*_TABLES)

    def _reading(self, *tables: str) -> sqlite3.Connection:
        """The connection, up to date for a query of `tables` (their waiting writes applied;
        every statement touches one table, so the other tables' may wait on)."""
        for table in tables:
            if table == "robots":
                if self._robot_dirty:
                    self._flush_robots()
            elif table == "meta":
                if self._meta_dirty:
                    self._begin_if_needed()
                    self._sql.executemany("INSERT OR REPLACE INTO meta VALUES (?, ?)",
                                          [(k, json.dumps(v) if text is None else text)
                                           for k, (text, v) in self._meta_dirty.items()])
                    self._meta_dirty.clear()
            elif self._queued.get(table):
                self._begin_if_needed()
                for sql, rows in itertools.groupby(self._queued.pop(table),
                                                   key=operator.itemgetter(0)):
                    self._sql.executemany(sql, [args for _, args in rows])
        return self._sql

    def _writing(self, *tables: str) -> sqlite3.Connection:
        """The connection, up to date for a statement that writes `tables` (inside a
        transaction, in SQLite's transaction)."""
        self._begin_if_needed()
        return self._reading(*tables)

    def _begin_if_needed(self) -> None:
        if self._in_transaction and not self._begun:
            self._sql.execute("BEGIN")
            self._begun = True

    def _flush_robots(self) -> None:
        self._begin_if_needed()
        for rid, cols in self._robot_dirty.items():
            self._sql.execute(
                f"UPDATE robots SET {', '.join(c + ' = ?' for c in cols)} WHERE id = ?",
                (*cols.values(), rid))
        self._robot_dirty.clear()

    def _write(self, sql: str, args: tuple[Any, ...]) -> None:
        """A statement whose answer nobody needs: at once to a file, later in memory."""
        if self._memory:
            self._queued.setdefault(_table_written(sql), []).append((sql, args))
        else:
            self._sql.execute(sql, args)

    def _write_many(self, sql: str, rows: Iterable[tuple[Any, ...]]) -> None:
        if self._memory:
            self._queued.setdefault(_table_written(sql), []).extend(
                (sql, args) for args in rows)
        else:
            self._sql.executemany(sql, rows)

    def _write_robot(self, rid: str, cols: dict[str, Any]) -> None:
        """Set columns of a robot's row (in memory: merged into what waits for that row)."""
        if self._memory:
            self._robot_dirty.setdefault(rid, {}).update(cols)
        else:
            self._sql.execute(
                f"UPDATE robots SET {', '.join(c + ' = ?' for c in cols)} WHERE id = ?",
                (*cols.values(), rid))

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        self._sql.close()
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self) -> KnowledgeBase:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @contextlib.contextmanager
    def transaction(self) -> Iterator[None]:
        """Group the writes inside into one commit (an award updates the whole robot list);
        inside another transaction it joins that one. On an exception nothing is written."""
        if self._in_transaction:
            yield
            return
        # what waits now came before: a rollback puts it back (SQLite's transaction, begun at
        # its first write, takes it in with the transaction's own writes)
        # (each table's list only grows until it is written, then it is replaced: its length
        # now says what of it came before)
        waiting = ({rid: dict(cols) for rid, cols in self._robot_dirty.items()},
                   dict(self._meta_dirty), [(t, q, len(q)) for t, q in self._queued.items()])
        self._in_transaction = True
        if not self._memory:
            self._sql.execute("BEGIN")
            self._begun = True
        try:
            yield
        except BaseException:
            self._in_transaction = False
            if self._begun:
                self._begun = False
                self._sql.execute("ROLLBACK")
            robots, meta, queued = waiting
            for _, q, n in queued:
                del q[n:]
            self._robot_dirty, self._meta_dirty = robots, meta
            self._queued = {t: q for t, q, _ in queued}
            self._states = None        # the mirrors may hold what was rolled back
            self._specs = None
            self._obstacles = None
            self._map_keys = None
            self._map_version += 1
            self._robot_rows.clear()
            self._robots_complete = False
            self._task_rows = None
            self._held = None
            self._holders = None
            self._meta.clear()
            self._meta_plain.clear()
            self._meta_complete = False
            raise
        self._in_transaction = False
        if self._begun:
            self._begun = False
            self._sql.execute("COMMIT")

    def journal_mode(self) -> str:
        return str(self._reading().execute("PRAGMA journal_mode").fetchone()[0])

    # ------------------------------------------------------------------ meta
    def set_meta(self, key: str, value: Any) -> None:
        if self._memory and type(value) in _PLAIN:     # encoded when it reaches SQLite
            self._meta_dirty[key] = (None, value)
            self._meta_plain[key] = value
            self._meta.pop(key, None)
            return
        self.set_meta_values({key: value})

    def set_meta_values(self, values: Mapping[str, Any]) -> None:
        """Several meta values in one statement (an award's key and the award: one write).

        >>> kb = KnowledgeBase()
        >>> kb.set_meta_values({"award_key": [3, 0, "R1"], "award": {"task": "T2"}})
        >>> kb.get_meta("award_key"), kb.get_meta("award")
        ([3, 0, 'R1'], {'task': 'T2'})
        >>> kb.close()
        """
        # the JSON text is also the copy a caller's later change cannot reach
        texts = [(key, json.dumps(value)) for key, value in values.items()]
        if self._memory:
            self._meta_dirty.update((key, (text, None)) for key, text in texts)
        else:
            self._sql.executemany("INSERT OR REPLACE INTO meta VALUES (?, ?)", texts)
        for key, text in texts:
            self._meta[key] = text
            self._meta_plain.pop(key, None)

    def get_meta(self, key: str, default: Any = None) -> Any:
        """A meta value (`default` when none is kept): a fresh copy, except a plain value
        (text, number, true/false, null), kept decoded (nothing can change one)."""
        if key in self._meta_plain:
            return self._meta_plain[key]
        if key in self._meta:
            text = self._meta[key]
        elif self._meta_complete:
            text = self._meta[key] = None
        else:
            row = self._reading("meta").execute(
                "SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
            text = self._meta[key] = None if row is None else str(row[0])
        if text is None:
            return default
        value = json.loads(text)
        if value is None or isinstance(value, str | int | float):   # bool is an int
            self._meta_plain[key] = value
        return value

    # ------------------------------------------------------------------ robot list
    def put_robot(self, robot: Robot) -> None:
        self._robot_rows.pop(robot.id, None)
        self._robots_complete = False
        self._held = None
        db = self._writing("robots")
        n = db.execute("SELECT COUNT(*) FROM robots").fetchone()[0]
        db.execute(
            "INSERT OR REPLACE INTO robots (id, spec, x, y, battery, failed, conditions, task, "
            "seen_at, ord) VALUES (?, ?, ?, ?, ?, ?, '{}', NULL, NULL, "
            "COALESCE((SELECT ord FROM robots WHERE id = ?), ?))",
            (robot.id, robot.model_dump_json(), robot.position[0], robot.position[1],
             robot.battery, int(robot.failed), robot.id, n))

    def update_robot(self, rid: str, *, position: Point | None = None,
                     battery: float | None = None, failed: bool | None = None,
                     conditions: dict[str, float] | None = None,
                     task: str | None = None, seen_at: float | None = None,
                     set_task: bool = False, out_of_service: bool | None = None) -> None:
        """Change what is known of a robot; `task` is written only with `set_task=True`."""
        cols: dict[str, Any] = {}
        if position is not None:
            cols["x"], cols["y"] = float(position[0]), float(position[1])
        if battery is not None:
            cols["battery"] = float(battery)
        if failed is not None:
            cols["failed"] = int(failed)
        if conditions is not None:
            cols["conditions"] = _sorted_json(conditions)
        if set_task:
            cols["task"] = task
        if seen_at is not None:
            cols["seen_at"] = float(seen_at)
        if out_of_service is not None:
            cols["out_of_service"] = int(out_of_service)
        if not cols:
            return
        self._write_robot(rid, cols)
        if set_task and self._held is not None and rid in self._held:
            self._held[rid] = task
        rec = self._robot_rows.get(rid)
        if rec is None:
            return
        # the row kept, written through with what reading it back would give (a robot's
        # pose and battery change every few ticks, and its agents read its row as often)
        self._robot_rows[rid] = RobotRecord(
            spec=rec.spec, position=rec.position if position is None else (cols["x"], cols["y"]),
            battery=rec.battery if battery is None else cols["battery"],
            failed=rec.failed if failed is None else bool(failed),
            conditions=rec.conditions if conditions is None else json.loads(cols["conditions"]),
            task=task if set_task else rec.task,
            seen_at=rec.seen_at if seen_at is None else cols["seen_at"],
            out_of_service=rec.out_of_service if out_of_service is None
            else bool(out_of_service))

    def set_robot_tasks(self, tasks: dict[str, str | None]) -> None:
        """Write the held task of many robots in one statement (an award's whole robot
        list: one `executemany` instead of a statement per robot, and only for the robots whose
        task changes). Unknown robots are skipped."""
        held = self._held_map()
        changed = {rid: tid for rid, tid in tasks.items() if rid in held and held[rid] != tid}
        for rid, tid in changed.items():
            held[rid] = tid
            rec = self._robot_rows.get(rid)
            if rec is not None:
                self._robot_rows[rid] = rec.with_task(tid)
        if self._memory:
            for rid, tid in changed.items():
                self._write_robot(rid, {"task": tid})
        elif changed:
            self._sql.executemany("UPDATE robots SET task = ? WHERE id = ?",
                                  [(t, rid) for rid, t in changed.items()])

    def _held_map(self) -> dict[str, str | None]:
        """The write-through mirror of every robot's held task (to write only what changes)."""
        if self._held is None:
            self._held = {rid: t for rid, t in self._reading("robots").execute(
                "SELECT id, task FROM robots")}
        return self._held

    def robot_record(self, rid: str) -> RobotRecord:
        """A robot's row (the same object until the row is written: read it, do not change
        its `conditions`)."""
        rec = self._robot_rows.get(rid)
        if rec is None and self._memory:
            rec = self._robot_mirror()[rid]
        if rec is None:
            row = self._reading("robots").execute(
                f"SELECT {_ROBOT_COLS} FROM robots WHERE id = ?", (rid,)).fetchone()
            if row is None:
                raise KeyError(rid)
            rec = self._robot_rows[rid] = self._robot_record(row)
        return rec

    def robot(self, rid: str) -> Robot:
        return self.robot_record(rid).as_robot()

    def _robot_mirror(self) -> dict[str, RobotRecord]:
        """In memory: every robot's row, in the robot order (read once after the list changed,
        keeping the rows kept)."""
        if not self._robots_complete:
            rows = self._reading("robots").execute(
                f"SELECT id, {_ROBOT_COLS} FROM robots ORDER BY ord").fetchall()
            self._robot_rows = {r[0]: self._robot_rows.get(r[0]) or self._robot_record(r[1:])
                                for r in rows}
            self._robots_complete = True
        return self._robot_rows

    def robot_records(self) -> list[RobotRecord]:
        if self._memory:    # fresh records, as a query gives
            return [r.fresh() for r in self._robot_mirror().values()]
        rows = self._reading("robots").execute(
            f"SELECT {_ROBOT_COLS} FROM robots ORDER BY ord").fetchall()
        return [self._robot_record(r) for r in rows]

    def robot_tasks(self) -> dict[str, str]:
        """Every robot that holds a task, with the task, in the robot order (one query, no
        record built: what each bid carries of who holds what)."""
        if self._memory:
            return {rid: r.task for rid, r in self._robot_mirror().items() if r.task is not None}
        return {str(r): str(t) for r, t in self._reading("robots").execute(
            "SELECT id, task FROM robots WHERE task IS NOT NULL ORDER BY ord")}

    def robot_holdings(self) -> list[tuple[str, str | None]]:
        """Every robot with the task it holds (None: none), in the robot order: what a look
        over the robot list for who holds what reads, without a fresh record per robot."""
        if self._memory:
            return [(rid, r.task) for rid, r in self._robot_mirror().items()]
        return [(str(r), None if t is None else str(t)) for r, t in self._reading(
            "robots").execute("SELECT id, task FROM robots ORDER BY ord")]

    def robot_ids(self) -> list[str]:
        if self._memory:
            return list(self._robot_mirror())
        return [r[0] for r in self._reading("robots").execute(
            "SELECT id FROM robots ORDER BY ord")]

    def out_of_service(self) -> set[str]:
        """The robots an operator took out of service (and has not returned)."""
        if self._memory:
            return {rid for rid, r in self._robot_mirror().items() if r.out_of_service}
        return {r[0] for r in self._reading("robots").execute(
            "SELECT id FROM robots WHERE out_of_service")}

    # ------------------------------------------------------------------ task list
    def seed(self, robots: Sequence[Robot], tasks: Sequence[Task]) -> None:
        """Fill the robot and task lists in one transaction (a robot's KB at mission start)."""
        self._robot_rows.clear()
        self._robots_complete = False
        self._task_rows = None
        self._held = None
        self._holders = None
        with self.transaction():
            db = self._writing("robots", "tasks")
            db.executemany(
                "INSERT OR REPLACE INTO robots (id, spec, x, y, battery, failed, conditions, "
                "task, seen_at, ord) VALUES (?, ?, ?, ?, ?, ?, '{}', NULL, NULL, ?)",
                [(r.id, _json(r), r.position[0], r.position[1], r.battery, int(r.failed), i)
                 for i, r in enumerate(robots)])
            db.executemany(
                "INSERT OR IGNORE INTO tasks (id, spec, status, holders, ord) "
                "VALUES (?, ?, 'pending', '[]', ?)",
                [(t.id, _json(t), i) for i, t in enumerate(tasks)])
        self._states = None
        self._specs = None

    def put_task(self, task: Task, status: str = "pending") -> None:
        """A task of the mission with a status (a known task id is left as it is)."""
        if self.add_task(task, None) and status != "pending":
            self._write("UPDATE tasks SET status = ? WHERE id = ?", (status, task.id))
            self._task_rows = None
            self._states = None

    def add_task(self, task: Task, added_by: str | None) -> bool:
        """A new task row, pending (`added_by`: the request that added it at run time); False
        when the task id is known already (nothing changes then)."""
        db = self._writing("tasks")
        n = db.execute("SELECT COUNT(*) FROM tasks").fetchone()[0]
        cur = db.execute(
            "INSERT OR IGNORE INTO tasks (id, spec, status, holders, ord, added) "
            "VALUES (?, ?, 'pending', '[]', ?, ?)",
            (task.id, task.model_dump_json(), n, added_by))
        if not cur.rowcount:
            return False
        self._task_rows = None      # read again when needed (a task added at run time: rare)
        if self._holders is not None:
            self._holders[task.id] = "[]"
        if self._states is not None:
            self._states[task.id] = ("pending", None)
        if self._specs is not None:
            self._specs[task.id] = task
        return True

    def task(self, tid: str) -> Task:
        """A task's spec as this robot knows it now (a task added at run time included, with
        its latest priority); KeyError for a task it does not know."""
        return self._spec_map()[tid]

    def _spec_map(self) -> dict[str, Task]:
        if self._specs is None:
            self._specs = {tid: _parse_task(spec) for tid, spec in
                           self._reading("tasks").execute(
                               "SELECT id, spec FROM tasks ORDER BY ord")}
        return self._specs

    def set_task_priority(self, tid: str, priority: Priority, rev: tuple[float, str]) -> bool:
        """Give a task a new priority, unless a change with a later stamp `rev` (issue time,
        request id) was applied already; True when the spec changed."""
        row = self._reading("tasks").execute(
            "SELECT rev FROM tasks WHERE id = ?", (tid,)).fetchone()
        if row is None:
            raise KeyError(tid)
        if row[0] is not None and tuple(json.loads(row[0])) >= tuple(rev):
            return False
        task = self.task(tid).model_copy(update={"priority": priority})
        self._write("UPDATE tasks SET spec = ?, rev = ? WHERE id = ?",
                    (task.model_dump_json(), json.dumps(list(rev)), tid))
        self._task_rows = None
        self._spec_map()[tid] = task
        return True

    def task_records(self, status: str | Sequence[str] | None = None) -> list[TaskRecord]:
        q = f"SELECT {_TASK_COLS} FROM tasks"
        args: tuple[Any, ...] = ()
        if status is not None:
            sts = (status,) if isinstance(status, str) else tuple(status)
            q += f" WHERE status IN ({', '.join('?' * len(sts))})"
            args = sts
        if self._memory:
            rows = self._task_mirror().values()
            return list(rows) if status is None else [r for r in rows if r.status in args]
        return [self._task_record(r) for r in self._reading("tasks").execute(q + " ORDER BY ord",
                                                                       args)]

    def task_record(self, tid: str) -> TaskRecord:
        if self._memory:
            return self._task_mirror()[tid]
        row = self._reading("tasks").execute(
            f"SELECT {_TASK_COLS} FROM tasks WHERE id = ?", (tid,)).fetchone()
        if row is None:
            raise KeyError(tid)
        return self._task_record(row)

    def _task_mirror(self) -> dict[str, TaskRecord]:
        """In memory: every task's record, in the task order (read once after the list
        changed, then kept in step with every write)."""
        if self._task_rows is None:
            self._task_rows = {r[0]: self._task_record(r[1:]) for r in self._reading(
                "tasks").execute(f"SELECT id, {_TASK_COLS} FROM tasks ORDER BY ord")}
        return self._task_rows

    def _task_row_changed(self, tid: str, **changes: Any) -> None:
        if self._task_rows is not None and tid in self._task_rows:
            self._task_rows[tid] = dataclasses.replace(self._task_rows[tid], **changes)

    def task_states(self) -> dict[str, tuple[str, bool | None]]:
        """Every task's (status, found), in task order (a copy; for fusing task lists)."""
        return dict(self._state_map())

    def task_state(self, tid: str) -> tuple[str, bool | None]:
        return self._state_map()[tid]

    def _state_map(self) -> dict[str, tuple[str, bool | None]]:
        """The write-through mirror of the tasks' (status, found): this object is the only
        writer of its file, so the mirror is read once and then kept in step."""
        if self._states is None:
            self._states = {tid: (st, None if f is None else bool(f)) for tid, st, f in
                            self._reading("tasks").execute(
                                "SELECT id, status, found FROM tasks ORDER BY ord")}
        return self._states

    def _task_record(self, row: tuple[Any, ...]) -> TaskRecord:
        spec, status, released_at, completed_at, found, holders, added, rev = row
        return TaskRecord(task=_parse_task(spec), status=status, released_at=released_at,
                          completed_at=completed_at, found=None if found is None else bool(found),
                          holders=tuple(json.loads(holders)), added=added,
                          rev=None if rev is None else _rev(json.loads(rev)))

    def _robot_record(self, row: tuple[Any, ...]) -> RobotRecord:
        spec, x, y, battery, failed, conditions, task, seen_at, oos = row
        return RobotRecord(spec=_parse_robot(spec), position=(float(x), float(y)),
                           battery=float(battery), failed=bool(failed),
                           conditions=json.loads(conditions), task=task, seen_at=seen_at,
                           out_of_service=bool(oos))

    def set_task_status(self, tid: str, status: str, t: float) -> bool:
        """Move a task forward (pending -> released -> completed or cancelled); never back,
        never out of completed or cancelled. True if moved."""
        cur, found = self._state_map()[tid]
        if not status_advances(cur, status):
            return False
        col = {"released": "released_at", "completed": "completed_at",
               "cancelled": "cancelled_at"}[status]
        extra = ", released_at = COALESCE(released_at, ?)" if status == "completed" else ""
        args: tuple[Any, ...] = (status, t, t, tid) if extra else (status, t, tid)
        self._write(f"UPDATE tasks SET status = ?, {col} = ?{extra} WHERE id = ?", args)
        if self._task_rows is not None and tid in self._task_rows:
            rec = self._task_rows[tid]
            if status == "released":
                self._task_row_changed(tid, status=status, released_at=float(t))
            elif status == "completed":
                self._task_row_changed(tid, status=status, completed_at=float(t), released_at=(
                    float(t) if rec.released_at is None else rec.released_at))
            else:
                self._task_row_changed(tid, status=status)
        self._state_map()[tid] = (status, found)
        return True

    def set_task_found(self, tid: str, found: bool) -> bool:
        """Record whether the task's target was found; True when this is news."""
        status, cur = self._state_map()[tid]
        if cur is not None:
            return False
        self._write("UPDATE tasks SET found = ? WHERE id = ?", (int(found), tid))
        self._task_row_changed(tid, found=bool(found))
        self._state_map()[tid] = (status, bool(found))
        return True

    def set_holders(self, holders: Mapping[str, Sequence[str]]) -> None:
        """Record who holds each task (a whole allocation, in one statement, for the tasks
        whose holders change)."""
        if self._holders is None:       # the write-through mirror of each task's JSON text
            self._holders = {tid: h for tid, h in self._reading("tasks").execute(
                "SELECT id, holders FROM tasks")}
        rows = [(text, tid) for tid, rs in holders.items()
                if tid in self._holders and self._holders[tid] != (text := json.dumps(list(rs)))]
        if not rows:
            return
        self._write_many("UPDATE tasks SET holders = ? WHERE id = ?", rows)
        for text, tid in rows:
            self._holders[tid] = text
            self._task_row_changed(tid, holders=tuple(json.loads(text)))

    # ------------------------------------------------------------------ requests
    def record_request(self, rid: str, t: float, op: str, doc: Mapping[str, Any],
                       issued: float | None, status: str, field: str | None = None,
                       message: str = "") -> bool:
        """Keep a request the robot received with what it made of it; False when a request
        with this id was kept before (a duplicate or a replay: nothing changes then)."""
        cur = self._writing("requests").execute(
            "INSERT OR IGNORE INTO requests VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            (rid, t, op, _sorted_json(doc), issued, status, field, message))
        return bool(cur.rowcount)

    def request_status(self, rid: str) -> tuple[str, str | None, str] | None:
        """(status, field, message) of a request kept before, else None."""
        row = self._reading("requests").execute(
            "SELECT status, field, message FROM requests WHERE id = ?", (rid,)).fetchone()
        return None if row is None else (str(row[0]), row[1], str(row[2]))

    def set_request_status(self, rid: str, status: str) -> None:
        self._write("UPDATE requests SET status = ? WHERE id = ?", (status, rid))

    def requests(self, status: str | None = None) -> list[dict[str, Any]]:
        """Requests kept, in the order received (optionally only those with `status`)."""
        q = "SELECT id, t, op, doc, issued, status, field, message FROM requests"
        args: tuple[str, ...] = ()
        if status is not None:
            q += " WHERE status = ?"
            args = (status,)
        return [{"id": i, "t": t, "op": op, "doc": json.loads(doc), "issued": issued,
                 "status": st, "field": f, "message": msg}
                for i, t, op, doc, issued, st, f, msg in self._reading("requests").execute(
                    q + " ORDER BY rowid", args)]

    # ------------------------------------------------------------------ map
    def add_obstacles(self, boxes: Iterable[Box], source: str, t: float) -> list[Box]:
        """Add obstacles to the map; returns the ones that were not known before."""
        new: list[Box] = []
        if self._map_keys is None:
            self._map_keys = {tuple(r) for r in self._reading("map_obstacles").execute(
                "SELECT xmin, ymin, xmax, ymax FROM map_obstacles")}
        added: list[tuple[Any, ...]] = []
        for b in boxes:
            key = (b.min[0], b.min[1], b.max[0], b.max[1])
            if key in self._map_keys:    # the row's key: the insert would be ignored
                continue
            # a key the mirror of every key lacks is not in the table: the insert adds a row
            self._write("INSERT OR IGNORE INTO map_obstacles VALUES (?, ?, ?, ?, ?, ?)",
                        (*key, source, t))
            self._map_keys.add(key)
            added.append(key)
            new.append(Box(min=b.min, max=b.max, known=True))
        if new:
            self._map_version += 1
            if self._obstacles is not None and t >= self._obstacles_found:
                # the rows come last in `obstacles`' order (found_at, then rowid): the mirror
                # takes them as SQLite gives them back (REAL columns, -0.0 read as 0.0),
                # instead of every row read again and made a Box again at each new obstacle
                self._obstacles.extend(Box(min=(float(k[0]) + 0.0, float(k[1]) + 0.0),
                                           max=(float(k[2]) + 0.0, float(k[3]) + 0.0))
                                       for k in added)
                self._obstacles_found = t
            else:
                self._obstacles = None
        return new

    @property
    def map_version(self) -> int:
        """Changes whenever the known map does (an obstacle added, a transaction undone)."""
        return self._map_version

    def obstacles(self) -> list[Box]:
        if self._obstacles is None:
            rows = self._reading("map_obstacles").execute(
                "SELECT xmin, ymin, xmax, ymax, found_at FROM map_obstacles "
                "ORDER BY found_at, rowid").fetchall()
            self._obstacles = [Box(min=(r[0], r[1]), max=(r[2], r[3])) for r in rows]
            self._obstacles_found = -math.inf if not rows or rows[-1][4] is None \
                else float(rows[-1][4])
        return list(self._obstacles)

    def map_key(self) -> tuple[tuple[float, float, float, float], ...]:
        """A hashable summary of the known map (robots that know the same map share a grid)."""
        return tuple(sorted((b.min[0], b.min[1], b.max[0], b.max[1]) for b in self.obstacles()))

    # ------------------------------------------------------------------ logs
    def log_pose(self, t: float, rid: str, p: Point) -> None:
        self._write("INSERT INTO poses VALUES (?, ?, ?, ?)", (t, rid, p[0], p[1]))

    def store_rates(self, process: str, t: float, robot: str, tasks: Sequence[str],
                    rates: Sequence[float]) -> None:
        self._write("INSERT INTO success_rates VALUES (?, ?, ?, ?, ?)",
                    (process, t, robot, json.dumps(list(tasks)),
                     json.dumps([float(x) for x in rates])))

    def rates(self, process: str) -> dict[str, dict[str, float]]:
        out: dict[str, dict[str, float]] = {}
        for robot, tasks, rates in self._reading("success_rates").execute(
                "SELECT robot, tasks, rates FROM success_rates WHERE process = ?", (process,)):
            out[robot] = dict(zip(json.loads(tasks), json.loads(rates), strict=True))
        return out

    def store_allocation(self, process: str, t: float, trigger: str,
                         assignments: dict[str, list[str]]) -> None:
        self._write("INSERT OR REPLACE INTO allocations VALUES (?, ?, ?, ?)",
                    (process, t, trigger, _sorted_json(assignments)))

    def allocations(self) -> list[tuple[str, float, str, dict[str, list[str]]]]:
        rows = self._reading("allocations").execute(
            "SELECT process, t, trigger, assignments FROM allocations ORDER BY t, rowid")
        return [(p, t, trig, json.loads(a)) for p, t, trig, a in rows]

    def store_observation(self, t: float, kind: str, task: str | None,
                          data: dict[str, Any]) -> None:
        """Keep an observation. In memory its JSON text is made only when the row is written
        to SQLite (most never are: a range scan's boxes were a tenth of a scan's cost), so
        `data` must not change after the call (every caller builds it for the call)."""
        self._write("INSERT INTO observations VALUES (?, ?, ?, ?)",
                    (t, kind, task, _JsonLater(data) if self._memory else _sorted_json(data)))

    def observations(self, kind: str | None = None) -> list[tuple[float, str, str | None,
                                                                  dict[str, Any]]]:
        """The observations stored (of one `kind`), in the order stored."""
        if self._memory and not self._observed_in_sql:   # all of them wait, in order
            rows: Iterable[tuple[Any, ...]] = [
                args for _, args in self._queued.get("observations", ())
                if kind is None or args[1] == kind]
        else:
            q = "SELECT t, kind, task, data FROM observations"
            if kind is not None:
                q += " WHERE kind = ?"
            self._observed_in_sql = True
            rows = self._reading("observations").execute(q, () if kind is None else (kind,))
        return [(t, k, task, json.loads(d if d.__class__ is str else _sorted_json(d.value)))
                for t, k, task, d in rows]

    def store_attempt(self, robot: str, task: str, started: float, ended: float,
                      success: bool, evidence: dict[str, Any]) -> None:
        """A mission record: what was known when the robot set off, and whether it succeeded."""
        self._write("INSERT INTO attempts VALUES (?, ?, ?, ?, ?, ?)",
                    (robot, task, started, ended, int(success), _sorted_json(evidence)))

    def attempts(self) -> list[dict[str, Any]]:
        out = []
        for robot, task, started, ended, outcome, ev in self._reading("attempts").execute(
                "SELECT robot, task, started, ended, outcome, evidence FROM attempts "
                "ORDER BY started, rowid"):
            out.append({"robot": robot, "task": task, "started": started, "ended": ended,
                        "success": bool(outcome), "evidence": json.loads(ev)})
        return out


class _JsonLater:
    """A value written to SQLite as its sorted JSON text, made when the row is written
    (`sqlite3` asks an object it cannot store for `__conform__`)."""

    __slots__ = ("value",)

    def __init__(self, value: Any) -> None:
        self.value = value

    def __conform__(self, protocol: object) -> str | None:
        return _sorted_json(self.value) if protocol is sqlite3.PrepareProtocol else None


#: the tables, and the one a writing statement writes
_TABLES = ("meta", "robots", "tasks", "requests", "map_obstacles", "poses", "success_rates",
           "allocations", "observations", "attempts")


@functools.cache
def _table_written(sql: str) -> str:
    """The table an INSERT or UPDATE statement writes.

    >>> _table_written("UPDATE tasks SET found = ? WHERE id = ?")
    'tasks'
    """
    table = re.search(r"^(?:INSERT(?: OR \w+)? INTO|UPDATE) (\w+)", sql)
    assert table is not None and table[1] in _TABLES, sql
    return table[1]


#: meta values of these types are kept decoded (`type`, not `isinstance`: the JSON of a str
#: enum's member or a numpy float reads back as a plain str or float)
_PLAIN = frozenset({str, int, float, bool, type(None)})


@functools.cache
def _template() -> tuple[sqlite3.Connection, threading.Lock]:
    """An empty in-memory database with the schema, made once per process, and its lock."""
    db = sqlite3.connect(":memory:", isolation_level=None, check_same_thread=False)
    db.executescript(SCHEMA)
    return db, threading.Lock()


def _memory_db() -> sqlite3.Connection:
    """A new in-memory database with the schema: a copy of the template's pages (a twentieth
    of the time the schema script takes).

    >>> [r[0] for r in _memory_db().execute("SELECT name FROM sqlite_master")][:2]
    ['meta', 'sqlite_autoindex_meta_1']
    """
    db = sqlite3.connect(":memory:", isolation_level=None, check_same_thread=False)
    template, lock = _template()
    with lock:
        template.backup(db)
    return db


#: `json.dumps(value, sort_keys=True)` without making an encoder per call (what `json.dumps`
#: does for any non-default option; observations are written every few ticks)
_sorted_json = json.JSONEncoder(sort_keys=True).encode

_ROBOT_COLS = "spec, x, y, battery, failed, conditions, task, seen_at, out_of_service"
_TASK_COLS = "spec, status, released_at, completed_at, found, holders, added, rev"


def _rev(raw: Sequence[Any]) -> tuple[float, str]:
    return (float(raw[0]), str(raw[1]))


#: a spec's JSON text parsed once per process (every robot of a fleet, and every run of a
#: campaign worker's family, stores the same specs; the models are frozen, so shared)
_parse_task = functools.lru_cache(maxsize=4096)(Task.model_validate_json)
_parse_robot = functools.lru_cache(maxsize=4096)(Robot.model_validate_json)

_JSON: dict[int, tuple[Robot | Task, str]] = {}


def _json(model: Robot | Task) -> str:
    """A spec's JSON, computed once per object (a fleet's KBs all store the same specs)."""
    hit = _JSON.get(id(model))
    if hit is None or hit[0] is not model:
        if len(_JSON) > 100_000:
            _JSON.clear()
        hit = _JSON[id(model)] = (model, model.model_dump_json())
    return hit[1]
