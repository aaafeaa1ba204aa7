"""Command-line interface: argument parsing and error reporting only.

Every command's work lives in `crm_cosim.commands`; here a
[`CrmCosimError`][crm_cosim.errors.CrmCosimError] becomes one line on stderr and an exit code:
0 success, 1 the work failed (a run, a build), 2 bad usage or a bad input file (scenario,
FMU, log), 130 interrupted ([`crm_cosim.errors`][crm_cosim.errors]).
"""

from __future__ import annotations

import argparse
import difflib
import re
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from crm_cosim import __version__
from crm_cosim.errors import CrmCosimError, ScenarioWarning
from crm_cosim.interrupts import ignore_further_interrupts

_INVALID_CHOICE = re.compile(r"invalid choice: '([^']*)' \(choose from (.*)\)")


def did_you_mean(given: str, choices: Sequence[str]) -> str:
    """``"; did you mean 'run'?"`` for the closest choice, else ``""``."""
    close = difflib.get_close_matches(given, list(choices), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


class _Parser(argparse.ArgumentParser):
    """argparse with usage errors on one line, like every other error (exit code 2), a
    "did you mean" for a mistyped command, and examples kept as written."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", argparse.RawDescriptionHelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        command = self.prog.removeprefix("crm-cosim").strip()
        where = f"{command}: " if command else ""
        invalid = _INVALID_CHOICE.search(message)
        if invalid:
            choices = re.findall(r"'([^']*)'", invalid.group(2))
            message += did_you_mean(invalid.group(1), choices)
        self.exit(2, f"crm-cosim: error: {where}{message} (see '{self.prog} --help')\n")


class _Renamed(argparse.Action):
    """An option's old name, still accepted for one release with a warning."""

    def __init__(self, option_strings: Sequence[str], dest: str, new: str = "",
                 **kwargs: Any) -> None:
        self.new = new
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        print(f"crm-cosim: warning: {option_string} is now called {self.new}; the old name "
              "goes in the next release", file=sys.stderr)
        setattr(namespace, self.dest, values)


def _examples(*lines: str) -> str:
    return "examples:\n" + "\n".join(f"  {line}" for line in lines)


def _scenario_arguments(parser: argparse.ArgumentParser) -> None:
    """The scenario file and its ``--set`` overrides (``run``, ``validate``, ``layout``)."""
    parser.add_argument("scenario", help="scenario TOML file, or the name of a shipped "
                                         "scenario ('crm-cosim scenarios' lists them)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE",
                        help="override a scenario value, KEY a dotted path, VALUE in TOML "
                             "syntax (e.g. model.n_clusters=8, "
                             "'phases.train.duration=5.0'); repeatable")


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="crm-cosim",
        description="Cluster regression model control of FMU plants, recorded to MCAP.",
        epilog=_examples("crm-cosim scenarios",
                         "crm-cosim run lorenz_fixed_point",
                         "crm-cosim replay logs/lorenz_fixed_point.mcap --plots figures",
                         "crm-cosim fmu info lorenz",
                         "crm-cosim <command> --help"))
    parser.add_argument("--version", action="version", version=f"crm-cosim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="<command>")

    run = sub.add_parser(
        "run", help="run a scenario: excite, identify, validate, control",
        description="Run every phase of a scenario, print the summary and write one MCAP log.",
        epilog=_examples(
            "crm-cosim run lorenz_fixed_point",
            "crm-cosim run my_scenario.toml --set model.n_clusters=8 -o logs/k8.mcap",
            "crm-cosim run lorenz_hopping --live --pace 1"))
    _scenario_arguments(run)
    run.add_argument("-o", "--output", metavar="LOG",
                     help="the MCAP log to write (default: the scenario's log key, else "
                          "logs/<scenario>-<time>.mcap)")
    run.add_argument("--log", dest="output", action=_Renamed, new="--output",
                     help=argparse.SUPPRESS)
    run.add_argument("--plots", metavar="DIR", help="write PNG figures into DIR")
    run.add_argument("--quiet", action="store_true", help="no progress bars")
    run.add_argument("--no-record", action="store_true", help="do not write an MCAP log")
    run.add_argument("--live", nargs="?", const="", metavar="HOST:PORT",
                     help="serve the run to Foxglove over its WebSocket protocol while it "
                          "runs (default 127.0.0.1:8765; port 0 picks a free one)")
    run.add_argument("--pace", type=float, metavar="FACTOR",
                     help="hold the run to FACTOR x real time (1 = real time; default: as "
                          "fast as it runs)")

    validate = sub.add_parser(
        "validate", help="check a scenario file without running it",
        description="Check a scenario file: its keys and values, the references between "
                    "phases, models and controllers, and every FMU it names (the file, its "
                    "binary for this platform, the variables). Nothing is run or written.",
        epilog=_examples("crm-cosim validate scenarios/lorenz_fixed_point.toml",
                         "crm-cosim validate my.toml --set controller.n_p=40"))
    _scenario_arguments(validate)

    migrate = sub.add_parser(
        "migrate", help="rewrite the old key names of a scenario file",
        description="Rewrite every renamed key and value of a scenario file to its current "
                    "name (comments and layout kept), and list what changed. The file is "
                    "rewritten in place unless --output names another.",
        epilog=_examples("crm-cosim migrate old.toml", "crm-cosim migrate old.toml -o new.toml"))
    migrate.add_argument("scenario", help="scenario TOML file")
    migrate.add_argument("-o", "--output", metavar="FILE",
                         help="write the migrated scenario into FILE (default: in place)")

    scenarios = sub.add_parser(
        "scenarios", help="list the shipped scenarios, or copy them into a folder",
        description="List the scenarios and sweeps that ship with crm-cosim (name and "
                    "description), or copy one of them, or all, into a folder to edit. "
                    "'crm-cosim run NAME' runs a shipped scenario as it is.",
        epilog=_examples("crm-cosim scenarios",
                         "crm-cosim scenarios --copy lorenz_hopping -o my_scenarios",
                         "crm-cosim scenarios --copy all -o my_scenarios"))
    scenarios.add_argument("--copy", metavar="NAME|all",
                           help="copy the shipped scenario or sweep NAME (sweeps/NAME), or "
                                "all of them (the folder's layout kept)")
    scenarios.add_argument("-o", "--output", metavar="DIR",
                           help="the folder to copy into (default: the working directory)")
    scenarios.add_argument("--force", action="store_true",
                           help="overwrite files that exist already")

    sweep = sub.add_parser(
        "sweep", help="run a scenario many times, varying keys, on a Dask cluster",
        description="Run a sweep file: a base scenario and the values to vary (grid, zip, "
                    "seeded random samples). Every run is an ordinary run with its own MCAP "
                    "log; the sweep writes one results table (Parquet and CSV) and its "
                    "figures. Runs on a local Dask cluster unless --scheduler is given.",
        epilog=_examples("crm-cosim sweep scenarios/sweeps/lorenz_training_time.toml",
                         "crm-cosim sweep my_sweep.toml --list",
                         "crm-cosim sweep my_sweep.toml --scheduler tcp://10.0.0.5:8786 "
                         "-o results/"))
    sweep.add_argument("sweep", help="sweep TOML file")
    sweep.add_argument("-o", "--output", metavar="DIR",
                       help="the sweep's folder: logs/, results.parquet, results.csv, "
                            "figures/ (default: logs/sweeps/<name>)")
    sweep.add_argument("--out", dest="output", action=_Renamed, new="--output",
                       help=argparse.SUPPRESS)
    sweep.add_argument("--scheduler", metavar="ADDRESS",
                       help="an existing Dask scheduler, tcp://HOST:PORT or tls://HOST:PORT "
                            "(default: a local cluster on 127.0.0.1)")
    sweep.add_argument("--scheduler-file", metavar="FILE",
                       help="the scheduler file of an existing Dask cluster")
    sweep.add_argument("--connect-timeout", dest="connect_timeout", type=float, default=20.0,
                       metavar="SECONDS",
                       help="how long an existing scheduler has to answer (default 20); a "
                            "run's own time is not limited")
    sweep.add_argument("--timeout", dest="connect_timeout", type=float, action=_Renamed,
                       new="--connect-timeout", help=argparse.SUPPRESS)
    sweep.add_argument("--workers", type=int, metavar="N",
                       help="worker processes of the local cluster (default: one per CPU, "
                            "at most one per run)")
    sweep.add_argument("--resume", action="store_true",
                       help="skip every run whose completed log for the same resolved "
                            "scenario is already in the folder")
    sweep.add_argument("--shared-logs", action="store_true",
                       help="the workers write the logs into the folder themselves (it must "
                            "be one they all see); default: logs come back to this machine")
    sweep.add_argument("--tls-ca-file", metavar="FILE", help="CA certificate for tls://")
    sweep.add_argument("--tls-cert", metavar="FILE", help="client certificate for tls://")
    sweep.add_argument("--tls-key", metavar="FILE", help="client key for tls://")
    sweep.add_argument("--list", action="store_true",
                       help="check every run and list them (index, run id, values); run "
                            "nothing")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")

    replay = sub.add_parser(
        "replay", help="summarise, analyse, refit and plot a recorded run",
        description="Recompute a recorded run's summary and cluster analysis from its MCAP "
                    "log (a log cut by a crash is read as far as it goes); refit the model, "
                    "draw the figures, export CSV and images. A sweep's folder or table: "
                    "its runs, one line each.",
        epilog=_examples("crm-cosim replay logs/run.mcap",
                         "crm-cosim replay logs/run.mcap --refit --plots figures",
                         "crm-cosim replay logs/run.mcap --export-csv csv/",
                         "crm-cosim replay logs/sweeps/lorenz_training_time"))
    replay.add_argument("log", help="MCAP log of a run, or a sweep's folder or table")
    replay.add_argument("--refit", action="store_true",
                        help="fit the model again from the logged training samples")
    replay.add_argument("--plots", metavar="DIR", help="write PNG figures into DIR")
    replay.add_argument("--export-csv", metavar="DIR", help="write each plant channel as CSV")
    replay.add_argument("--export-images", metavar="DIR",
                        help="write every logged image as a file (one folder per topic)")

    fmu = sub.add_parser("fmu", help="build or inspect FMUs",
                         epilog=_examples("crm-cosim fmu build", "crm-cosim fmu info lorenz",
                                          "crm-cosim fmu info path/to/model.fmu"))
    fmu_sub = fmu.add_subparsers(dest="fmu_command", required=True, metavar="<fmu command>")
    build = fmu_sub.add_parser("build", help="build the built-in FMUs from their sources",
                               epilog=_examples("crm-cosim fmu build",
                                                "crm-cosim fmu build lorenz --force"))
    build.add_argument("names", nargs="*", help="which built-in FMUs (default: all)")
    build.add_argument("--force", action="store_true", help="rebuild even if up to date")
    info = fmu_sub.add_parser("info", help="list an FMU's variables, FMI version and kinds",
                              epilog=_examples("crm-cosim fmu info lorenz",
                                               "crm-cosim fmu info path/to/model.fmu"))
    info.add_argument("fmu", help="path to an .fmu file, or a built-in name")

    layout = sub.add_parser(
        "layout", help="write a Foxglove layout for a scenario's log",
        description="Write a Foxglove layout (JSON, for Layouts > Import from file) whose "
                    "panels show the scenario's plants, cluster label, MPC prediction and "
                    "target, events, images and summary; for a log or a --live run.",
        epilog=_examples("crm-cosim layout scenarios/lorenz_hopping.toml -o hopping.json"))
    _scenario_arguments(layout)
    layout.add_argument("-o", "--output", metavar="FILE",
                        help="write the layout into FILE (default: stdout)")

    schema = sub.add_parser(
        "schema", help="write the JSON Schema of scenario files (for editors)",
        description="Write the JSON Schema of scenario files, for TOML editors that check "
                    "and complete keys (taplo, Even Better TOML).",
        epilog=_examples("crm-cosim schema -o crm-cosim.schema.json"))
    schema.add_argument("-o", "--output", metavar="FILE",
                        help="write the schema into FILE (default: stdout)")
    return parser


def _dispatch(args: argparse.Namespace) -> int:
    from crm_cosim import commands

    if args.command == "fmu":
        if args.fmu_command == "build":
            return commands.fmu_build_command(args.names, force=args.force)
        return commands.fmu_info_command(args.fmu)
    return {"replay": commands.replay_command, "validate": commands.validate_command,
            "run": commands.run_command, "schema": commands.schema_command,
            "layout": commands.layout_command, "migrate": commands.migrate_command,
            "scenarios": commands.scenarios_command,
            "sweep": commands.sweep_command}[args.command](args)


def _silence_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's final flush cannot fail again."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def _show_scenario_warnings() -> None:
    """Print a [`ScenarioWarning`][crm_cosim.errors.ScenarioWarning] as one
    ``crm-cosim: warning:`` line, once per message; other warnings as Python shows them."""
    import warnings

    shown = warnings.showwarning

    def show(message: Warning | str, category: type[Warning], *args: Any, **kwargs: Any
             ) -> None:
        if issubclass(category, ScenarioWarning):
            print(f"crm-cosim: warning: {message}", file=sys.stderr)
        else:
            shown(message, category, *args, **kwargs)

    warnings.showwarning = show


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``crm-cosim`` console script."""
    parser = _build_parser()
    args = parser.parse_args(argv)
    _show_scenario_warnings()
    # the Foxglove SDK's own chatter (a client dropped, a subscription refused) is not
    # ours to print: the command reports what concerns the user in its own lines
    import logging

    logging.getLogger("foxglove").addHandler(logging.NullHandler())
    logging.getLogger("foxglove").propagate = False
    try:
        return _dispatch(args)
    except CrmCosimError as error:
        if error.exit_code == 130:
            ignore_further_interrupts()
        print(f"crm-cosim: error: {error.one_line()}", file=sys.stderr)
        return error.exit_code
    except KeyboardInterrupt:
        ignore_further_interrupts()
        print("crm-cosim: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of stdout went away (``| head``): stop quietly
        _silence_stdout()
        return 141  # 128 + SIGPIPE, as a shell reports a process the pipe killed
    except OSError as error:  # the file system said no (a path not covered above)
        where = f"{error.filename}: " if error.filename else ""
        print(f"crm-cosim: error: {where}{error.strerror or error}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
