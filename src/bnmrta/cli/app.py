"""The `bnmrta` command line: a thin edge over the library.

Every command turns `InputError` (and table errors) into one line on stderr and exit code 2, so a
bad file never produces a traceback.
"""

from __future__ import annotations

import json
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, TypeVar

import typer
from rich.console import Console

from bnmrta.core.tables import TableError
from bnmrta.errors import InputError

if TYPE_CHECKING:
    from bnmrta.cli.serve import ServeOptions

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Multi-robot task allocation with task Bayesian networks.")
err = Console(stderr=True, highlight=False)
out = Console(highlight=False)

T = TypeVar("T")


def guarded(fn: Callable[[], T]) -> T:
    """Run a command body: warnings become one line each, bad input one line and exit 2."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        # a library's deprecation notice (FastAPI importing OpenTelemetry's renamed module) is
        # not the user's to act on: "default" above would otherwise print it beside any error
        warnings.simplefilter("ignore", DeprecationWarning)
        try:
            return fn()
        except (InputError, TableError) as e:
            err.print(f"error: {e}", markup=False, soft_wrap=True)
            raise typer.Exit(2) from None
        finally:
            for w in caught:
                err.print(f"warning: {w.message}", markup=False, soft_wrap=True)


MissionArg = Annotated[Path, typer.Argument(help="Mission file (YAML or JSON).")]
Overwrite = Annotated[bool, typer.Option("--overwrite", help="Replace a report already in "
                                                           "--report (once the new one is "
                                                           "complete).")]


@app.command()
def rates(
    mission: MissionArg,
    cpts: Annotated[str | None, typer.Option(help="Table set name or file (overrides the "
                                                   "mission's cpts).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Print the success-rate table of the tasks released at the start (like Table 8.5)."""
    from bnmrta.cli.rates import rates_command

    raise typer.Exit(guarded(lambda: rates_command(mission, cpts, as_json)))


@app.command()
def schema() -> None:
    """Print the JSON Schema of mission files."""
    from bnmrta.io.mission_file import mission_schema

    sys.stdout.write(mission_schema() + "\n")


@app.command()
def tables(
    ref: Annotated[str, typer.Argument(help="Table set name (expert, thesis-as-run, "
                                            "thesis-trained) or file.")],
    out_path: Annotated[Path | None, typer.Option("--out", help="Write it to a file.")] = None,
) -> None:
    """Validate a table set and print it (or write it to a file, to edit)."""
    from bnmrta.io.outputs import check_output_file
    from bnmrta.io.tables_file import load_tables, save_tables

    def body() -> None:
        if out_path is not None:
            check_output_file(out_path, "--out")
        ts = load_tables(ref)
        if out_path is None:
            sys.stdout.write(json.dumps(ts.to_dict(), indent=1) + "\n")
        else:
            save_tables(ts, out_path)
            err.print(f"wrote {out_path}")

    guarded(body)


@app.command()
def network(
    mission: MissionArg,
    task: Annotated[str, typer.Option("--task", help="Task id.")],
    robot: Annotated[str, typer.Option("--robot", help="Robot id.")],
    fmt: Annotated[str, typer.Option("--format", help="bif, xmlbif, svg or png.")] = "bif",
    out_path: Annotated[Path, typer.Option("--out", help="Output file.")] = Path("network.bif"),
    cpts: Annotated[str | None, typer.Option(help="Table set name or file.")] = None,
) -> None:
    """Export one task's network for one robot, with its tables, or draw it."""
    from bnmrta.cli.network import network_command

    code = guarded(lambda: network_command(mission, task, robot, fmt, out_path, cpts))
    raise typer.Exit(code)


@app.command()
def allocate(
    mission: MissionArg,
    rates_path: Annotated[Path | None, typer.Option("--rates", help="CSV laid out like the "
                                                                    "thesis tables.")] = None,
    solver: Annotated[str, typer.Option(help="exact, ga, greedy, auction or cbba.")] = "exact",
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Allocate the tasks released at the start (or those of --rates) under Rules I-VI."""
    from bnmrta.cli.allocate import allocate_command

    code = guarded(lambda: allocate_command(mission, rates_path, solver, as_json))
    raise typer.Exit(code)


@app.command()
def train(
    records: Annotated[list[Path], typer.Argument(help="Records: CSV, knowledge-base file, "
                                                       "report folder or a campaign's "
                                                       "attempts.parquet (several: all of "
                                                       "them).")],
    out_path: Annotated[Path, typer.Option("--out", help="Learned table-set file.")],
    mission: Annotated[Path | None, typer.Option("--mission", help="Mission whose tasks the "
                                                                   "records belong to (not "
                                                                   "needed for "
                                                                   "attempts.parquet).")]
    = None,
    cpts: Annotated[str | None, typer.Option(help="Table set EM starts from (default: the "
                                                  "mission's, or expert).")] = None,
    augment: Annotated[str | None, typer.Option(help="Augmentation preset (thesis, "
                                                     "facts).")] = None,
    until_ll: Annotated[float | None, typer.Option(help="Stop once the log-likelihood "
                                                        "exceeds this.")] = None,
    tol: Annotated[float | None, typer.Option(help="Stop on this relative improvement.")] = None,
    max_iter: Annotated[int | None, typer.Option(help="Stop after this many iterations.")] = None,
    plot: Annotated[Path | None, typer.Option(help="Draw log-likelihood per iteration.")] = None,
    holdout: Annotated[int | None, typer.Option(help="Choose the number of updates that best "
                                                     "predicts held-out missions, in this "
                                                     "many folds (searched up to --max-iter, "
                                                     "default 100).")] = None,
) -> None:
    """Learn the tables from mission records by EM."""
    from bnmrta.cli.train import train_command

    code = guarded(lambda: train_command(records, mission, out_path, augment, until_ll, tol,
                                         max_iter, plot, cpts=cpts, holdout=holdout))
    raise typer.Exit(code)


Serve = Annotated[bool, typer.Option("--serve", help="Serve the operator's console (web page, "
                                                      "REST API, websocket) while it runs.")]
Host = Annotated[str, typer.Option(help="Console address (default loopback only).")]
Port = Annotated[int, typer.Option(help="Console port (0: any free port).")]
TokenFile = Annotated[Path | None, typer.Option(help="Console bearer token file (default: a "
                                                     "new token, printed).")]
Linger = Annotated[float, typer.Option(help="Seconds the console keeps serving once the run "
                                            "is over.")]


def _serve_options(serve: bool, host: str, port: int, token_file: Path | None,
                   linger: float) -> ServeOptions | None:
    from bnmrta.cli.serve import ServeOptions

    return ServeOptions(host, port, token_file, linger) if serve else None


@app.command()
def run(
    scenario: Annotated[Path, typer.Argument(help="Mission file to simulate.")],
    report: Annotated[Path | None, typer.Option(help="Write a report folder here.")] = None,
    seed: Annotated[int | None, typer.Option(help="Random seed (default: the mission's).")] = None,
    serve: Serve = False,
    speed: Annotated[float, typer.Option(help="With --serve: simulated seconds per wall "
                                              "second.")] = 1.0,
    host: Host = "127.0.0.1",
    port: Port = 8765,
    token_file: TokenFile = None,
    linger: Linger = 0.0,
    overwrite: Overwrite = False,
) -> None:
    """Run a whole mission in simulation, with live progress and a report."""
    from bnmrta.cli.run import run_command

    code = guarded(lambda: run_command(
        scenario, report, seed, serve=_serve_options(serve, host, port, token_file, linger),
        speed=speed, overwrite=overwrite))
    raise typer.Exit(code)


@app.command(name="serve")
def serve_cmd(
    report: Annotated[Path | None, typer.Argument(help="Report folder (or run.mcap) to "
                                                       "replay.")] = None,
    join: Annotated[bool, typer.Option("--join", help="Attach to a running live team "
                                                      "instead.")] = False,
    mission: Annotated[Path | None, typer.Option("--mission", help="With --join: the team's "
                                                                   "mission file.")] = None,
    connect: Annotated[list[str] | None, typer.Option(help="With --join: a zenoh endpoint of "
                                                           "the team (repeatable).")] = None,
    key_file: Annotated[Path | None, typer.Option(help="With --join: the team key file (else "
                                                       "$BNMRTA_TEAM_KEY).")] = None,
    zenoh_config: Annotated[Path | None, typer.Option(help="zenoh JSON5 config.")] = None,
    mode: Annotated[str | None, typer.Option(help="zenoh mode: peer or client.")] = None,
    host: Host = "127.0.0.1",
    port: Port = 8765,
    token_file: TokenFile = None,
    timeout: Annotated[float | None, typer.Option(help="Stop serving after this many "
                                                       "seconds.")] = None,
    linger: Linger = 0.0,
) -> None:
    """The operator's console: replay a report, or join a running live team."""
    from bnmrta.cli.serve import ServeOptions, serve_command

    code = guarded(lambda: serve_command(
        report, ServeOptions(host, port, token_file, linger), join=join, mission=mission,
        connect=connect, key_file=key_file, zenoh_config=zenoh_config, mode=mode,
        timeout=timeout))
    raise typer.Exit(code)


@app.command()
def generate(
    family: Annotated[str, typer.Argument(help="Mission family: search_rescue or warehouse.")],
    seed: Annotated[int, typer.Option(help="Seed: the same seed and parameters give the same "
                                           "mission.")] = 0,
    param: Annotated[list[str] | None, typer.Option("--param", help="A family parameter, "
                                                    "name=value (repeatable; "
                                                    "docs/evaluation.md lists them).")] = None,
    out_path: Annotated[Path, typer.Option("--out", help="Mission file to write.")]
    = Path("mission.yaml"),
) -> None:
    """Write a random mission of a family as a mission file."""
    from bnmrta.cli.generate import generate_command

    code = guarded(lambda: generate_command(family, seed, param or [], out_path))
    raise typer.Exit(code)


@app.command()
def evaluate(
    campaign: Annotated[Path, typer.Argument(help="Campaign file (YAML).")],
    out: Annotated[Path, typer.Option("--out", help="Results folder (a rerun resumes it).")],
    scheduler: Annotated[str | None, typer.Option(help="Address of a running Dask scheduler, "
                                                       "e.g. tcp://127.0.0.1:8786 (default: a "
                                                       "local cluster).")] = None,
    workers: Annotated[int | None, typer.Option(help="Worker processes of the local cluster "
                                                     "(default: one per core).")] = None,
    flush_every: Annotated[float, typer.Option(min=0.0, help="Write the results that arrived "
                                                             "to DIR every so many seconds: "
                                                             "the most a killed run loses.")
                           ] = 2.0,
) -> None:
    """Run a campaign of generated missions under several policies, on Dask."""
    from bnmrta.cli.evaluate import evaluate_command

    raise typer.Exit(guarded(lambda: evaluate_command(campaign, out, scheduler, workers,
                                                      flush_every=flush_every)))


Endpoints = Annotated[list[str] | None, typer.Option(help="zenoh endpoint, e.g. "
                                                        "tcp/127.0.0.1:7447 (repeatable).")]
Mode = Annotated[str | None, typer.Option(help="zenoh mode: peer (default) or client (through "
                                               "a router given with --connect).")]
StartTimeout = Annotated[float, typer.Option(help="Wall seconds to wait for the mission to "
                                                  "start.")]


@app.command()
def robot(
    mission: Annotated[Path, typer.Option("--mission", help="Mission file.")],
    robot_id: Annotated[str, typer.Option("--id", help="This robot's id.")],
    connect: Endpoints = None,
    listen: Endpoints = None,
    kb: Annotated[Path | None, typer.Option(help="Knowledge-base file (rejoin from it).")] = None,
    key_file: Annotated[Path | None, typer.Option(help="Team key file (else "
                                                       "$BNMRTA_TEAM_KEY).")] = None,
    zenoh_config: Annotated[Path | None, typer.Option(help="zenoh JSON5 config (TLS, "
                                                           "access control).")] = None,
    speed: Annotated[float, typer.Option(help="Mission-time speed-up.")] = 1.0,
    timeout: Annotated[float | None, typer.Option(help="Wall-clock bound, seconds.")] = None,
    fresh: Annotated[bool, typer.Option(help="Ignore an existing knowledge base.")] = False,
    mode: Mode = None,
    start_timeout: StartTimeout = 120.0,
) -> None:
    """Run one robot's agents live, on the wall clock, over eclipse-zenoh."""
    from bnmrta.cli.live import robot_command

    code = guarded(lambda: robot_command(mission, robot_id, connect=connect, listen=listen,
                                         kb=kb, key_file=key_file, zenoh_config=zenoh_config,
                                         speed=speed, timeout=timeout, fresh=fresh,
                                         mode=mode, start_timeout=start_timeout))
    raise typer.Exit(code)


@app.command()
def world(
    mission: Annotated[Path, typer.Option("--mission", help="Mission file.")],
    connect: Endpoints = None,
    listen: Endpoints = None,
    key_file: Annotated[Path | None, typer.Option(help="Team key file.")] = None,
    zenoh_config: Annotated[Path | None, typer.Option(help="zenoh JSON5 config.")] = None,
    report: Annotated[Path | None, typer.Option(help="Write the report here.")] = None,
    seed: Annotated[int | None, typer.Option(help="Random seed.")] = None,
    speed: Annotated[float, typer.Option(help="Mission-time speed-up.")] = 1.0,
    timeout: Annotated[float | None, typer.Option(help="Wall-clock bound, seconds.")] = None,
    mode: Mode = None,
    start_timeout: StartTimeout = 120.0,
    serve: Serve = False,
    host: Host = "127.0.0.1",
    port: Port = 8765,
    token_file: TokenFile = None,
    linger: Linger = 0.0,
    overwrite: Overwrite = False,
    report_in_place: Annotated[bool, typer.Option("--report-in-place", hidden=True,
                                                  help="--report is a folder "
                                                  "`launch` staged: write into it as it is.")]
    = False,
) -> None:
    """Serve the simulated world to robot processes, watch the mission, write the report."""
    from bnmrta.cli.live import world_command

    code = guarded(lambda: world_command(mission, listen=listen, connect=connect,
                                         key_file=key_file, zenoh_config=zenoh_config,
                                         report=report, seed=seed, speed=speed,
                                         timeout=timeout, mode=mode,
                                         start_timeout=start_timeout,
                                         serve=_serve_options(serve, host, port, token_file,
                                                              linger),
                                         overwrite=overwrite, report_in_place=report_in_place))
    raise typer.Exit(code)


@app.command()
def router(
    listen: Endpoints = None,
    zenoh_config: Annotated[Path | None, typer.Option(help="zenoh JSON5 config.")] = None,
    timeout: Annotated[float | None, typer.Option(help="Wall-clock bound, seconds.")] = None,
) -> None:
    """Run a zenoh router for robot and world processes started with --mode client."""
    from bnmrta.cli.live import router_command

    code = guarded(lambda: router_command(listen, zenoh_config=zenoh_config, timeout=timeout))
    raise typer.Exit(code)


@app.command()
def launch(
    scenario: Annotated[Path, typer.Argument(help="Mission file.")],
    report: Annotated[Path | None, typer.Option(help="Write the report here.")] = None,
    speed: Annotated[float, typer.Option(help="Mission-time speed-up.")] = 1.0,
    timeout: Annotated[float | None, typer.Option(help="Wall-clock bound, seconds.")] = None,
    topology: Annotated[str, typer.Option(help="mesh (peer to peer) or router (every "
                                               "process a client of one zenoh router).")]
    = "mesh",
    serve: Serve = False,
    host: Host = "127.0.0.1",
    port: Port = 8765,
    token_file: TokenFile = None,
    linger: Linger = 0.0,
    overwrite: Overwrite = False,
) -> None:
    """Start the world and the whole team as processes on loopback and run the mission."""
    from bnmrta.cli.live import launch_command

    code = guarded(lambda: launch_command(
        scenario, report, speed=speed, timeout=timeout, topology=topology,
        serve=_serve_options(serve, host, port, token_file, linger), overwrite=overwrite))
    raise typer.Exit(code)


@app.command()
def request(
    mission: Annotated[Path, typer.Option("--mission", help="Mission file of the running "
                                                            "team.")],
    body: Annotated[str, typer.Argument(metavar="JSON|@FILE", help="The request: JSON, or "
                                        "@FILE (YAML or JSON), e.g. '{\"op\": \"cancel_task\", "
                                        "\"task\": \"T2\"}'.")],
    connect: Endpoints = None,
    key_file: Annotated[Path | None, typer.Option(help="Team key file (else "
                                                       "$BNMRTA_TEAM_KEY).")] = None,
    zenoh_config: Annotated[Path | None, typer.Option(help="zenoh JSON5 config.")] = None,
    mode: Mode = None,
    name: Annotated[str, typer.Option(help="This operator's name (endpoint "
                                           "operator/NAME).")] = "cli",
    speed: Annotated[float, typer.Option(help="The team's mission-time speed-up.")] = 1.0,
    timeout: Annotated[float, typer.Option(help="Wall seconds to wait for the robots' "
                                                "acknowledgements.")] = 10.0,
) -> None:
    """Send one run-time request (add, cancel or re-prioritise a task, a robot out of or back
    in service) to a running live team; exit 0 once every robot alive acknowledged it."""
    from bnmrta.cli.request import request_command

    code = guarded(lambda: request_command(mission, body, connect=connect, key_file=key_file,
                                           zenoh_config=zenoh_config, mode=mode, name=name,
                                           speed=speed, timeout=timeout))
    raise typer.Exit(code)


def main() -> None:
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
