"""`bnmrta train`: learn a table set from records and write it where missions load it (`cpts:`).

The records come from one or more sources (records CSVs, knowledge bases, report folders: a
report holds one run, so several runs are several folders). The mission says which skills
each task needs and, through its `cpts:`, the tables EM starts from. Bad input raises
`InputError` (one line, exit 2 in the app) before anything is written; records of tasks the
mission does not have are skipped with a note; the tables and the plot are written together or
not at all.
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
from bnmrta.io.tables_file import UnnormalisedTablesWarning, mission_tables, tables_text
from bnmrta.learning.augment import PRESETS, Augmentation
from bnmrta.learning.augment import augment as augment_records
from bnmrta.learning.em import EMLearner, task_skills
from bnmrta.learning.records import Record
from bnmrta.learning.store import load_records
from bnmrta.mission.records import records_source

#: Iteration cap when only a threshold or a tolerance is given (or nothing at all).
DEFAULT_MAX_ITER = 1000
#: Relative improvement that stops training when no criterion is given.
DEFAULT_TOL = 1e-6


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
                          title: str = "Log-likelihood vs iterations during training") -> bytes:
    """The log-likelihood plot as PNG, SVG or PDF bytes."""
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
    ax.legend(loc="lower right")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt)
    return buf.getvalue()


def train_command(records_path: Path | Sequence[Path], mission_path: Path, out_path: Path,
                  augment: str | None, until_ll: float | None, tol: float | None,
                  max_iter: int | None, plot_path: Path | None, *,
                  console: Console | None = None) -> int:
    """Train the mission's tables on the records (one source or several); write them to
    `out_path`. Returns 0.

    Progress and notes go to `console` (stderr by default); bad input raises `InputError`
    before anything is written, and nothing is written unless every output can be.
    """
    con = console or Console(stderr=True, highlight=False)

    def say(message: str) -> None:
        con.print(message, markup=False, soft_wrap=True)

    _check_outputs(Path(out_path), None if plot_path is None else Path(plot_path))
    until_ll, tol, cap = stopping(until_ll, tol, max_iter)
    spec = _augmentation(augment)
    mission = load_mission(mission_path)
    init = _initial_tables(mission, say)
    tasks = task_skills(mission.tasks)
    sources = [Path(records_path)] if isinstance(records_path, str | Path) else \
        [Path(p) for p in records_path]
    mine = _mission_records(sources, tasks, say)
    if spec is not None:
        before = len(mine)
        mine = augment_records(mine, tasks, spec, bin_width=init.cost_bin_width,
                               n_bins=init.n_cost_bins)
        say(f"augmented {before} records to {len(mine)} ({augment})")
    learner = EMLearner(init, until_ll=until_ll, tol=tol, max_iter=cap,
                        name=Path(out_path).stem)
    _fit_with_progress(learner, mine, tasks, ", ".join(map(str, sources)), cap, con)
    _write_outputs(learner, Path(out_path), None if plot_path is None else Path(plot_path),
                   until_ll)
    why = {"until_ll": f"log-likelihood reached {until_ll:g}" if until_ll is not None else "",
           "tol": f"relative improvement below {tol:g}" if tol is not None else "",
           "max_iter": f"{cap} iterations"}[learner.stop_reason_]
    say(f"trained on {learner.n_records_} records ({learner.n_patterns_} patterns) of "
        f"{len({r.task for r in mine})} tasks: {learner.n_iter_} iterations, log-likelihood "
        f"{learner.log_likelihood_[-1]:.2f} (stopped: {why})")
    say(f"wrote {out_path}" + (f" and {plot_path}" if plot_path else ""))
    return 0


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


def _initial_tables(mission: Mission, say: Callable[[str], None]) -> TableSet:
    """The tables EM starts from: the mission's `cpts:` (unnormalised ones are allowed)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnnormalisedTablesWarning)
        init = mission_tables(mission)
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
                   until_ll: float | None) -> None:
    """The learned tables and the plot, together (`write_together`): both are drawn and
    written in full beside their destinations before either is moved into place."""
    if not learner.tables_.normalised:
        raise InputError(str(out_path), None, "the learned tables are not normalised (H was "
                                              "not learned and the initial H is not); a "
                                              "mission could not load them")
    plot = None if plot_path is None else render_log_likelihood(
        learner.log_likelihood_, _plot_format(plot_path), threshold=until_ll)
    files: dict[Path, str | bytes] = {out_path: tables_text(learner.tables_, out_path)}
    if plot_path is not None and plot is not None:
        files[plot_path] = plot
    try:
        write_together(files)
    except OSError as e:
        raise InputError(str(e.filename or out_path), None,
                         f"cannot write: {e.strerror or e}") from None
