"""The CLI's commands (``validate``, ``migrate``, ``run``, ``scenarios``, ``sweep``,
``replay``, ``fmu build``, ``fmu info``, ``schema``, ``layout``):
arguments in, a summary printed, an exit code out; the work itself is the runner's and the
built-in registry's."""

from __future__ import annotations

import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from crm_cosim.builtin.shipped import (
    copy_shipped,
    find_shipped_scenario,
    shipped_scenarios,
    shipped_sweeps,
)
from crm_cosim.errors import RunInterrupted, ScenarioError, UsageError
from crm_cosim.interrupts import ignore_further_interrupts
from crm_cosim.model.base import is_cluster_model
from crm_cosim.runner.fitting import k_selection_curve
from crm_cosim.runner.plots import output_directory, plots_from_arrays
from crm_cosim.runner.replay import (
    compare_with_log,
    export_csv,
    export_images,
    format_analysis,
    load_replay,
    refit,
    replay_summary,
    training_data,
)
from crm_cosim.runner.run import run_scenario
from crm_cosim.runner.summary import format_summary
from crm_cosim.scenario import (
    load_scenario,
)


# ------------------------------------------------------------------------- CLI
def scenario_file(text: str) -> str:
    """A command's scenario argument as a file: the path when it exists, else the shipped
    scenario of that name (``lorenz_hopping``); a name that is neither is a
    [`ScenarioError`][crm_cosim.errors.ScenarioError] with the closest shipped name."""
    if Path(text).exists():
        return text
    if "/" not in text and "\\" not in text:
        shipped = find_shipped_scenario(text)
        if shipped is not None:
            return str(shipped)
        import difflib

        names = [scenario.name for scenario in shipped_scenarios()]
        close = difflib.get_close_matches(text.removesuffix(".toml"), names, n=1, cutoff=0.6)
        if close:
            raise ScenarioError(f"{text}: no scenario file, and no shipped scenario of that "
                                f"name; did you mean {close[0]!r}? ('crm-cosim scenarios' "
                                "lists them)")
    return text


def validate_command(args: Any) -> int:
    """``crm-cosim validate <file>``: check the scenario (and its FMUs) without running."""
    scenario = load_scenario(scenario_file(args.scenario), overrides=args.overrides)
    print(f"{args.scenario}: ok — {len(scenario.plants)} plant(s), {len(scenario.phases)} "
          f"phase(s), {scenario.duration:g} {scenario.time_unit} simulated at step "
          f"{scenario.step_size:g} {scenario.time_unit}")
    return 0


def migrate_command(args: Any) -> int:
    """``crm-cosim migrate <file> [--output FILE]``: rewrite a scenario's old key names
    (comments and layout kept); exit 0 also when there was nothing to rewrite."""
    import tomlkit
    from tomlkit.exceptions import TOMLKitError

    from crm_cosim.scenario import renamed

    source = Path(args.scenario)
    try:
        document = tomlkit.parse(source.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UsageError(f"{source}: scenario file not found") from None
    except (OSError, UnicodeDecodeError) as error:
        raise UsageError(f"{source}: cannot read scenario file: {error}") from None
    except TOMLKitError as error:
        raise UsageError(f"{source}: invalid TOML: {error}") from None
    changes = renamed.renamed(document)
    target = Path(args.output) if args.output else source
    if not changes:
        print(f"{source}: no old names; nothing to rewrite")
        if target == source:
            return 0
    renamed.migrate(document)
    try:
        target.write_text(tomlkit.dumps(document), encoding="utf-8")
    except OSError as error:
        raise UsageError(f"--output {target}: cannot write the scenario: "
                         f"{error.strerror or error}") from None
    for key, message in changes:
        print(f"{source}: {key}: {message}")
    print(f"{target}: {len(changes)} name(s) rewritten")
    return 0


def run_command(args: Any) -> int:
    """``crm-cosim run <file>``: run a scenario (a file, or a shipped one by name), print the
    summary."""
    scenario = load_scenario(scenario_file(args.scenario), overrides=args.overrides)
    if args.plots:  # before the run, so a bad folder costs nothing

        output_directory(args.plots, "--plots")
    live = _start_live_view(args.live) if args.live is not None else None
    if args.pace is not None and not args.pace > 0:
        raise UsageError(f"--pace: expected a factor > 0, got {args.pace:g}")
    try:
        result = run_scenario(scenario, args.output, record=not args.no_record, quiet=args.quiet,
                              plots=args.plots, live=live, pace=args.pace)
    except RunInterrupted as stop:
        ignore_further_interrupts()  # stopping already: print the summary undisturbed
        summary = getattr(stop, "summary", None)
        if summary is not None:
            print(format_summary(summary))
        raise
    finally:
        if live is not None:
            live.stop()
    print(format_summary(result.summary))
    if result.log_path is not None:
        print(f"log: {result.log_path}")
    return 0


def _start_live_view(text: str) -> Any:
    """Start ``--live``'s server (one line and exit 2 when it cannot listen); say where, and
    warn when it listens beyond this machine."""
    from crm_cosim.recording.live import LiveView, is_loopback, parse_address

    address = parse_address(text)
    if not is_loopback(address.host):
        print(f"crm-cosim: warning: --live {address} listens beyond this machine, and the "
              "Foxglove protocol has no authentication: anyone who reaches that port can "
              "watch the run", file=sys.stderr)
    view = LiveView(address)
    print(f"crm-cosim: live view on {view.url} (Foxglove: Open connection, Foxglove "
          "WebSocket)", file=sys.stderr, flush=True)
    return view


def scenarios_command(args: Any) -> int:
    """``crm-cosim scenarios [--copy NAME|all -o DIR]``: list the shipped scenarios and
    sweeps (name and description), or copy one or all of them into a folder."""
    if args.copy is None:
        if args.output is not None:
            raise UsageError("scenarios: -o/--output needs --copy NAME|all")
        for title, found in (("scenarios (crm-cosim run NAME)", shipped_scenarios()),
                             ("sweeps (copy them, then crm-cosim sweep FILE)", shipped_sweeps())):
            print(f"{title}:")
            width = max(len(item.name) for item in found)
            for item in found:
                print(f"  {item.name:<{width}}  {item.description}")
        return 0
    written = copy_shipped(args.copy, args.output or ".", overwrite=args.force)
    for path in written:
        print(f"wrote {path}")
    return 0


def sweep_command(args: Any) -> int:
    """``crm-cosim sweep <file>``: run every run of a sweep, write its table and figures;
    exit 1 when a run failed (the table says which), 130 on Ctrl-C."""
    from crm_cosim.errors import CrmCosimError
    from crm_cosim.sweep.engine import interrupted_error, run_sweep
    from crm_cosim.sweep.spec import load_sweep

    spec = load_sweep(args.sweep)
    if args.list:
        from crm_cosim.sweep.engine import plan_runs

        runs = plan_runs(spec)
        print(f"sweep {spec.name}: {len(runs)} runs of {spec.base_path}, each checked")
        for run in runs:
            values = ", ".join(f"{k}={v!r}" for k, v in run.values.items()) or "(the base)"
            print(f"  run {run.index} [{run.run_id}]: {values}")
        return 0
    security = None
    if args.tls_ca_file or args.tls_cert or args.tls_key:
        from distributed.security import Security

        missing = [o for o, v in (("--tls-ca-file", args.tls_ca_file),
                                  ("--tls-cert", args.tls_cert), ("--tls-key", args.tls_key))
                   if not v]
        if missing:
            raise UsageError(f"TLS needs --tls-ca-file, --tls-cert and --tls-key; missing: "
                             f"{', '.join(missing)}")
        security = Security(tls_ca_file=args.tls_ca_file, tls_client_cert=args.tls_cert,
                            tls_client_key=args.tls_key, require_encryption=True)
    if security is None and (args.scheduler or "").startswith("tls://"):
        raise UsageError(f"--scheduler {args.scheduler}: TLS needs --tls-ca-file, --tls-cert "
                         "and --tls-key")
    if args.scheduler and args.scheduler_file:
        raise UsageError("give --scheduler or --scheduler-file, not both")
    if not args.connect_timeout > 0:
        raise UsageError(f"--connect-timeout must be > 0 seconds, got {args.connect_timeout}")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be at least 1, got {args.workers}")
    out = Path(args.output) if args.output else Path("logs") / "sweeps" / spec.name
    outcome = run_sweep(spec, out, scheduler=args.scheduler,
                        scheduler_file=args.scheduler_file, security=security,
                        workers=args.workers, resume=args.resume,
                        shared_logs=args.shared_logs, progress=not args.quiet,
                        connect_timeout=args.connect_timeout)
    if outcome.interrupted:
        ignore_further_interrupts()  # stopping already: print what was done undisturbed
    done = [row for row in outcome.rows if row["status"] == "completed"]
    print(f"sweep {spec.name}: {len(done)} of {len(outcome.rows)} runs completed")
    print(f"table: {outcome.table} and {outcome.csv}")
    for figure in outcome.figures:
        print(f"figure: {figure}")
    if outcome.interrupted:
        raise interrupted_error(outcome)
    failed = outcome.failed
    if failed:
        first = failed[0]
        raise CrmCosimError(f"sweep {spec.name}: {len(failed)} of {len(outcome.rows)} runs "
                            f"failed (the first, run {first['index']}: {first['error']}); "
                            f"see {outcome.csv}")
    return 0


def _model_name(name: str) -> str:
    """``the model`` for the default ``[model]``, ``model NAME`` for a named one."""
    return "the model" if name == "model" else f"model {name}"


def replay_command(args: Any) -> int:
    """``crm-cosim replay``: print the summary and analysis; refit, plots, CSV and image
    export.  A sweep's folder or table: its runs, one line each."""
    target = Path(args.log)
    if (target.is_dir() and ((target / "results.parquet").exists()
                             or (target / "results.csv").exists())) \
            or target.suffix in (".parquet", ".csv"):
        from crm_cosim.sweep.table import describe_sweep, read_sweep

        print(describe_sweep(read_sweep(target)))
        return 0
    export_images_to = getattr(args, "export_images", None)
    for option, folder in (("--plots", args.plots), ("--export-csv", args.export_csv),
                           ("--export-images", export_images_to)):
        if folder:  # before the work, so a bad folder costs nothing
            output_directory(folder, option)
    replay = load_replay(args.log, refit_unlogged=args.refit)
    if replay.log.truncated:
        print(f"crm-cosim: warning: {replay.log.truncation}", file=sys.stderr)
    print(format_summary(replay_summary(replay)))
    for name, how in replay.rebuilt_by.items():
        print(f"{_model_name(name)}: {how}")
    text = format_analysis(replay)
    if text:
        print(text)
    status = 0
    if args.refit:
        records = replay.log.models
        for name in replay.models:
            refitted = refit(replay, name)
            identical, largest, compared = compare_with_log(records.get(name, {}), refitted)
            if identical:
                print(f"refit of {_model_name(name)}: reproduces the logged model exactly "
                      f"({compared} fitted arrays bit for bit)")
            else:
                print(f"refit of {_model_name(name)}: DIFFERS from the logged model (largest "
                      f"difference {largest:.3g} over {compared} arrays)")
                status = 1
    if args.plots:
        k_curves = {}
        for name, message in replay.log.models.items():
            if message.get("k_selection"):
                k_curves[name] = message["k_selection"]
            elif name in replay.models and is_cluster_model(replay.models[name]):
                _, X, _ = training_data(replay, name)
                k_curves[name] = k_selection_curve(
                    X, replay.scenario.all_models[name], replay.scenario.seeds.random_state)
        written = plots_from_arrays(args.plots, replay.scenario, replay.data, replay.models,
                                    replay.analysis, k_curves)
        print(f"plots: {len(written)} figures in {args.plots}")
    if args.export_csv:
        written = export_csv(replay.log, args.export_csv)
        print(f"csv: {', '.join(str(p) for p in written)}")
    if export_images_to:
        written = export_images(replay.log, export_images_to)
        print(f"images: {len(written)} files in {export_images_to}")
    return status


def fmu_build_command(names: Iterable[str], force: bool = False) -> int:
    """``crm-cosim fmu build [NAMES] [--force]``: build the built-in FMUs (default all)."""
    from crm_cosim.builtin import built_in_fmu, get_fmu_spec, is_stale, registered_fmus

    selected = list(names) or list(registered_fmus())
    for name in selected:
        spec = get_fmu_spec(name)
        for version in sorted(spec.kinds):
            stale = force or is_stale(name, version)
            path = built_in_fmu(name, version, force=force)
            state = "built" if stale else "up to date"
            kinds = "+".join(spec.kinds[version])
            print(f"{name} FMI {version} ({kinds}): {state}: {path}")
    return 0


def fmu_info_command(path_or_name: str) -> int:
    """``crm-cosim fmu info <file.fmu | name>``: print an FMU's interface."""
    from crm_cosim.builtin import built_in_fmu, get_fmu_spec, registered_fmus
    from crm_cosim.cosim.fmi import describe_fmu
    from crm_cosim.errors import FMUError

    path = Path(path_or_name)
    if path_or_name in registered_fmus() and not path.exists():
        paths = [built_in_fmu(path_or_name, version)
                 for version in sorted(get_fmu_spec(path_or_name).kinds)]
    elif not path.exists():
        raise FMUError(f"FMU not found: {path} (nor a built-in FMU: "
                       f"{', '.join(registered_fmus())})")
    else:
        paths = [path]
    print("\n\n".join(describe_fmu(p) for p in paths))
    return 0


def schema_command(args: Any) -> int:
    """``crm-cosim schema [--output FILE]``: the JSON Schema of scenario files."""
    import json

    from crm_cosim.scenario.schema import scenario_json_schema

    text = json.dumps(scenario_json_schema(), indent=2, ensure_ascii=False) + "\n"
    return _write_output(text, args.output, "schema")


def layout_command(args: Any) -> int:
    """``crm-cosim layout <file> [--output FILE]``: the scenario's Foxglove layout."""
    from crm_cosim.runner.layout import foxglove_layout

    text = foxglove_layout(load_scenario(scenario_file(args.scenario),
                                         overrides=args.overrides))
    return _write_output(text, args.output, "layout")


def _write_output(text: str, output: str | None, what: str) -> int:
    """A command's document to stdout, or into ``--output`` (one line when it cannot)."""
    if output is None:
        sys.stdout.write(text)
        return 0
    try:
        Path(output).write_text(text, encoding="utf-8")
    except OSError as error:
        raise UsageError(f"--output {output}: cannot write the {what}: "
                         f"{error.strerror or error}") from None
    print(f"{what}: {output}")
    return 0
