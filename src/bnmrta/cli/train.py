"""`bnmrta train`: learn a table set from records and write it where missions load it (`cpts:`).

The records come from one or more sources (records CSVs, knowledge bases, report folders: a
report holds one run, so several runs are several folders; a campaign's attempts.parquet). The
mission says which skills each task needs and, through its `cpts:`, the tables EM starts from;
a campaign's attempts say both themselves (the skills each task needed; `--cpts`, expert by
default). Bad input raises `InputError` (one line, exit 2 in the app) before anything is
written; records of tasks the mission does not have are skipped with a note; the tables and the
plot are written together or not at all.
"""

from __future__ import annotations

import io
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from bnmrta.core.domain import Mission
from bnmrta.core.tables import TableSet
from bnmrta.errors import InputError
from bnmrta.io.files import write_atomic, write_together
from bnmrta.io.mission_file import load_mission
from bnmrta.io.outputs import check_output_file
from bnmrta.io.tables_file import (
    UnnormalisedTablesWarning,
    load_tables,
    mission_tables,
    tables_text,
)
from bnmrta.learning.augment import PRESETS, Augmentation
from bnmrta.learning.augment import augment as augment_records
from bnmrta.learning.em import EMLearner, task_skills
from bnmrta.learning.holdout import HoldoutCurve, held_out_curve
from bnmrta.learning.records import Record
from bnmrta.learning.store import attempt_tasks, attempts_by_mission, is_parquet, load_records
from bnmrta.mission.records import records_source

#: Iteration cap when only a threshold or a tolerance is given (or nothing at all).
DEFAULT_MAX_ITER = 1000
#: Relative improvement that stops training when no criterion is given.
DEFAULT_TOL = 1e-6
#: Most updates `--holdout` scores when `--max-iter` is not given.
DEFAULT_HOLDOUT_MAX_ITER = 100


def stopping(until_ll: float | None, tol: float | None,
             max_iter: int | None) -> tuple[float | None, float | None, int]:
    """The criteria EM uses: those given (any one stops it), else a tolerance of 1e-6; always
    capped at `max_iter` or 1000 updates."""
    if max_iter is not None and max_iter < 1:
        raise InputError("--max-iter", None, f"must be at least 1, not {max_iter}")
    if tol is not None and not tol > 0:
        raise InputError("--tol", None, f"must be a positive relative improvement, not {tol}")
    if until_ll is None and tol is None and max_iter is None:
        tol = DEFAULT_TOL
    return until_ll, tol, max_iter if max_iter is not None else DEFAULT_MAX_ITER


def _plot_format(path: Path) -> str:
    fmt = path.suffix.lower().lstrip(".") or "png"
    if fmt not in ("png", "svg", "pdf"):
        raise InputError(str(path), "--plot", "the plot must be a .png, .svg or .pdf file")
    return fmt


def plot_log_likelihood(history: Sequence[float], path: str | Path, *,
                        threshold: float | None = None,
                        title: str = "Log-likelihood vs iterations during training") -> None:
    """Draw log-likelihood against iteration like thesis Fig. 10.1 (PNG, SVG or PDF by suffix)."""
    p = Path(path)
    write_atomic(p, render_log_likelihood(history, _plot_format(p), threshold=threshold,
                                          title=title))


def render_log_likelihood(history: Sequence[float], fmt: str, *,
                          threshold: float | None = None,
                          title: str = "Log-likelihood vs iterations during training",
                          held_out: HoldoutCurve | None = None) -> bytes:
    """The log-likelihood plot as PNG, SVG or PDF bytes (with `held_out`, the held-out
    missions' curve on its own axis, and the count chosen)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.0), dpi=120)
    ax = fig.add_subplot()
    ax.plot(range(len(history)), history, marker="o", markersize=3, linewidth=1.2,
            label="log-likelihood")
    if threshold is not None:
        ax.axhline(threshold, color="tab:red", linestyle="--", linewidth=1,
                   label=f"threshold {threshold:g}")
    ax.set_xlabel("iteration (M-step updates)")
    ax.set_ylabel("log-likelihood")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    lines, labels = ax.get_legend_handles_labels()
    if held_out is not None:
        right = ax.twinx()
        right.plot(range(len(held_out.held_out)), held_out.held_out, color="tab:green",
                   linewidth=1.2, label=f"held-out missions ({held_out.folds} folds)")
        right.axvline(held_out.best, color="tab:green", linestyle=":", linewidth=1,
                      label=f"chosen: {held_out.best} updates")
        right.set_ylabel("held-out log-likelihood")
        more, names = right.get_legend_handles_labels()
        lines, labels = lines + more, labels + names
    ax.legend(lines, labels, loc="lower right")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt)
    return buf.getvalue()


def train_command(records_path: Path | Sequence[Path], mission_path: Path | None,
                  out_path: Path, augment: str | None, until_ll: float | None,
                  tol: float | None, max_iter: int | None, plot_path: Path | None, *,
                  console: Console | None = None, cpts: str | None = None,
                  holdout: int | None = None) -> int:
    """Train the mission's tables on the records (one source or several); write them to
    `out_path`. Returns 0.

    Without a mission every source must be a campaign's attempts.parquet: the tasks (and the
    skills each needs) come from the attempts, the initial tables from `cpts` (expert by
    default).

    Without a mission the records must be a campaign's attempts.parquet: its tasks (and the
    skills each needs) come from the attempts, the initial tables from `cpts` (expert by
    default). With `holdout` (K folds) the number of updates is the one that predicts
    held-out missions best (`bnmrta.learning.holdout`), searched up to `max_iter` (default
    100). Progress and notes go to `console` (stderr by default); bad input raises
    `InputError` before anything is written, and nothing is written unless every output can be.
    """
    con = console or Console(stderr=True, highlight=False)

    def say(message: str) -> None:
        con.print(message, markup=False, soft_wrap=True)

    _check_outputs(Path(out_path), None if plot_path is None else Path(plot_path))
    if holdout is not None:
        _check_holdout(holdout, until_ll, tol)
        max_iter = DEFAULT_HOLDOUT_MAX_ITER if max_iter is None else max_iter
    until_ll, tol, cap = stopping(until_ll, tol, max_iter)
    spec = _augmentation(augment)
    sources = [Path(records_path)] if isinstance(records_path, str | Path) else \
        [Path(p) for p in records_path]
    if mission_path is not None:
        mission = load_mission(mission_path)
        init = _initial_tables(mission, say, cpts)
        tasks = task_skills(mission.tasks)
    else:
        init, tasks = _campaign_tasks(sources, cpts)
    mine = _mission_records(sources, tasks, say)

    def prepare(records: list[Record]) -> list[Record]:
        if spec is None:
            return records
        return augment_records(records, tasks, spec, bin_width=init.cost_bin_width,
                               n_bins=init.n_cost_bins)

    curve = None
    if holdout is not None:
        curve = _choose_updates(_missions(sources, tasks, holdout), tasks,
                                EMLearner(init, max_iter=cap), holdout, prepare, con)
        say(_curve_summary(curve))
        until_ll, tol, cap = None, None, curve.best
    if spec is not None:
        before = len(mine)
        mine = prepare(mine)
        say(f"augmented {before} records to {len(mine)} ({augment})")
    learner = EMLearner(init, until_ll=until_ll, tol=tol, max_iter=cap,
                        name=Path(out_path).stem)
    _fit_with_progress(learner, mine, tasks, ", ".join(map(str, sources)), cap, con)
    _write_outputs(learner, Path(out_path), None if plot_path is None else Path(plot_path),
                   until_ll, curve)
    why = {"until_ll": f"log-likelihood reached {until_ll:g}" if until_ll is not None else "",
           "tol": f"relative improvement below {tol:g}" if tol is not None else "",
           "max_iter": f"{cap} iterations" if curve is None else
           f"{cap} iterations, the best on held-out missions"}[learner.stop_reason_]
    say(f"trained on {learner.n_records_} records ({learner.n_patterns_} patterns) of "
        f"{len({r.task for r in mine})} tasks: {learner.n_iter_} iterations, log-likelihood "
        f"{learner.log_likelihood_[-1]:.2f} (stopped: {why})")
    say(f"wrote {out_path}" + (f" and {plot_path}" if plot_path else ""))
    return 0


def _check_holdout(folds: int, until_ll: float | None, tol: float | None) -> None:
    if folds < 2:
        raise InputError("--holdout", None, f"needs at least 2 folds, not {folds}")
    given = "--until-ll" if until_ll is not None else "--tol" if tol is not None else None
    if given is not None:
        raise InputError("--holdout", None, f"chooses the number of updates itself; give it "
                                            f"without {given} (--max-iter bounds the search)")


def _missions(sources: Sequence[Path], tasks: Mapping[str, Sequence[str]],
              folds: int) -> list[list[Record]]:
    """Each mission's records of the tasks: one per mission of a campaign's attempts.parquet,
    one per other source (a knowledge base or records file holds one run or is taken as one)."""
    out: list[list[Record]] = []
    for p in sources:
        src = records_source(p)
        groups = attempts_by_mission(src) if is_parquet(src) else [load_records(src)]
        out += [kept for g in groups if (kept := [r for r in g if r.task in tasks])]
    if len(out) < folds:
        raise InputError("--holdout", None, f"{len(out)} missions cannot fill {folds} folds (a "
                                            "campaign's attempts.parquet gives one per "
                                            "mission, any other source one)")
    return out


def _choose_updates(missions: list[list[Record]], tasks: Mapping[str, Sequence[str]],
                    learner: EMLearner, folds: int,
                    prepare: Callable[[list[Record]], list[Record]],
                    con: Console) -> HoldoutCurve:
    with Progress(TextColumn("held-out folds"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=con, transient=False) as progress:
        bar = progress.add_task("folds", total=folds)
        curve = held_out_curve(missions, tasks, learner, folds, prepare=prepare,
                               on_fold=lambda n: progress.update(bar, completed=n))
    return curve


def _curve_summary(c: HoldoutCurve) -> str:
    return (f"held-out log-likelihood ({c.folds} folds of {c.missions} missions): "
            f"{c.held_out[0]:.2f} with the initial tables, best {c.held_out[c.best]:.2f} "
            f"after {c.best} updates, {c.held_out[-1]:.2f} after {c.max_iter}")


def _check_outputs(out_path: Path, plot_path: Path | None) -> None:
    """Refuse outputs that could not be written, before any training (or writing) starts."""
    check_output_file(out_path, "--out")
    if plot_path is not None:
        _plot_format(plot_path)
        check_output_file(plot_path, "--plot")
        if plot_path.resolve() == out_path.resolve():
            raise InputError(str(plot_path), "--plot", "is the --out file too")


def _augmentation(augment: str | None) -> Augmentation | None:
    if augment is None or augment == "none":
        return None
    spec = PRESETS.get(augment)
    if spec is None:
        raise InputError("--augment", None, f"unknown preset {augment!r} (known: none, "
                                            f"{', '.join(PRESETS)})")
    return spec


def _campaign_tasks(sources: Sequence[Path], cpts: str | None
                    ) -> tuple[TableSet, dict[str, tuple[str, ...]]]:
    """The initial tables and the tasks (with their skills) of campaign attempts."""
    tasks: dict[str, tuple[str, ...]] = {}
    for p in sources:
        if not is_parquet(records_source(p)):
            raise InputError(str(p), "--mission", "records other than a campaign's "
                                                  "attempts.parquet need the mission they "
                                                  "belong to")
        for tid, skills in attempt_tasks(p).items():
            if tasks.setdefault(tid, skills) != skills:
                raise InputError(str(p), f"task {tid}", f"needs {list(skills)} here and "
                                 f"{list(tasks[tid])} in another source; train per family "
                                 "(--mission)")
    return load_tables(cpts or "expert"), tasks


def _initial_tables(mission: Mission, say: Callable[[str], None],
                    override: str | None = None) -> TableSet:
    """The tables EM starts from: `override` or the mission's `cpts:` (unnormalised ones are
    allowed)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnnormalisedTablesWarning)
        init = mission_tables(mission, override)
    if not init.normalised:
        say(f"note: initial tables {init.name!r} are not normalised; the first M-step "
            "replaces the tables it learns")
    return init


def _mission_records(sources: Sequence[Path], tasks: Mapping[str, Sequence[str]],
                     say: Callable[[str], None]) -> list[Record]:
    """The records of the mission's tasks from every source, in order (others are skipped
    with a note)."""
    records = [r for p in sources for r in load_records(records_source(p))]
    mine = [r for r in records if r.task in tasks]
    if not mine:
        raise InputError(", ".join(map(str, sources)), None,
                         f"no records of the mission's tasks ({', '.join(tasks)})")
    if len(mine) < len(records):
        other = sorted({r.task for r in records if r.task not in tasks})
        say(f"note: skipped {len(records) - len(mine)} records of tasks not in the mission: "
            f"{', '.join(other)}")
    return mine


def _fit_with_progress(learner: EMLearner, records: list[Record],
                       tasks: Mapping[str, Sequence[str]], source: str, cap: int,
                       con: Console) -> None:
    with Progress(TextColumn("training"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("log-likelihood {task.fields[ll]}"), TimeElapsedColumn(),
                  console=con, transient=False) as progress:
        bar = progress.add_task("train", total=cap, ll="-")

        def step(n: int, ll: float) -> None:
            progress.update(bar, completed=n, ll=f"{ll:.2f}")

        try:
            learner.fit(records, tasks, callback=step)
        except ValueError as e:
            raise InputError(source, None, str(e)) from None
        progress.update(bar, total=learner.n_iter_, completed=learner.n_iter_,
                        ll=f"{learner.log_likelihood_[-1]:.2f}")


def _write_outputs(learner: EMLearner, out_path: Path, plot_path: Path | None,
                   until_ll: float | None, curve: HoldoutCurve | None = None) -> None:
    """The learned tables and the plot, together (`write_together`): both are drawn and
    written in full beside their destinations before either is moved into place."""
    if not learner.tables_.normalised:
        raise InputError(str(out_path), None, "the learned tables are not normalised (H was "
                                              "not learned and the initial H is not); a "
                                              "mission could not load them")
    plot = None if plot_path is None else render_log_likelihood(
        learner.log_likelihood_, _plot_format(plot_path), threshold=until_ll, held_out=curve)
    tables = learner.tables_
    if curve is not None:
        tables = tables.with_tables(meta={**tables.meta, "held_out": {
            "folds": curve.folds, "missions": curve.missions, "best_updates": curve.best,
            "log_likelihood": round(curve.held_out[curve.best], 6),
            "initial_log_likelihood": round(curve.held_out[0], 6)}})
    files: dict[Path, str | bytes] = {out_path: tables_text(tables, out_path)}
    if plot_path is not None and plot is not None:
        files[plot_path] = plot
    try:
        write_together(files)
    except OSError as e:
        raise InputError(str(e.filename or out_path), None,
                         f"cannot write: {e.strerror or e}") from None
