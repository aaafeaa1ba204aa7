"""Cost of MCAP recording on the reference scenario, measured in one process.

Runs ``scenarios/lorenz_fixed_point.toml`` end to end (25 s simulated at 0.001 s, 500 MPC
solves) without and with recording, alternately, ``--repeat`` times each, and prints the
best wall times, their ratio (goal ≤ 1.5), and the recorder's own throughput (messages
per second when the logged run is written again from memory).

    PYTHONPATH=. python benchmarks/bench_recording.py [--repeat 2] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from crm_cosim.cosim.protocols import PlantInfo, RunInfo
from crm_cosim.recording import MCAPRecorder, read_log
from crm_cosim.runner.run import run_scenario
from crm_cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def rewrite(log_path: Path, target: Path) -> tuple[int, float, float]:
    """Write a logged run again through a fresh recorder (every plant step, record and
    cluster state); returns (messages, wall seconds, CPU seconds spent in the recorder)."""
    log = read_log(log_path)
    plants = list(log.plants.values())
    info = RunInfo(float(np.median(np.diff(plants[0].t))),
                   tuple(PlantInfo(p.name, p.input_names, p.output_names) for p in plants))
    records = [(t, "/mpc", message) for t, message in _messages(log_path, "/mpc")]
    start, cpu = time.perf_counter(), time.process_time()
    recorder = MCAPRecorder(target, config=log.config)
    recorder.on_start(info)
    for plant in plants:
        inputs, outputs = plant.inputs, plant.outputs
        for k, t in enumerate(plant.t.tolist()):
            recorder.on_step(t, plant.name, inputs[k], outputs[k])
    for t, topic, message in records:
        recorder.on_record(float(t), topic, message)
    if log.crm_state is not None:
        state = log.crm_state
        recorder.write_crm_states(state["t"], state["label"], state["coefficients"],
                                  state["distance"], state["features"])
    recorder.on_end(float(plants[0].t[-1]), None)
    return (recorder.message_count, time.perf_counter() - start,
            time.process_time() - cpu)


def _messages(path: Path, topic: str) -> list[tuple[float, dict]]:
    with open(path, "rb") as stream:
        return [(message.log_time / 1e9, json.loads(message.data))
                for _, _, message in make_reader(stream).iter_messages(topics=[topic])]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    args = parser.parse_args()
    scenario = load_scenario(ROOT / "scenarios" / "lorenz_fixed_point.toml",
                             overrides=args.overrides)
    plain, recorded, plain_cpu, recorded_cpu = [], [], [], []
    with tempfile.TemporaryDirectory() as folder:
        log = Path(folder) / "bench.mcap"
        for _ in range(args.repeat):
            start, cpu = time.perf_counter(), time.process_time()
            run_scenario(scenario, record=False, quiet=True)
            plain.append(time.perf_counter() - start)
            plain_cpu.append(time.process_time() - cpu)
            start, cpu = time.perf_counter(), time.process_time()
            result = run_scenario(scenario, log, record=True, quiet=True)
            recorded.append(time.perf_counter() - start)
            recorded_cpu.append(time.process_time() - cpu)
        size = log.stat().st_size
        messages, seconds, cpu_seconds = rewrite(log, Path(folder) / "again.mcap")
    solves = result.summary["controllers"]["controller"]["solver"]["solves"]
    print(f"scenario lorenz_fixed_point: {scenario.duration:g} s simulated at "
          f"{scenario.step_size:g} s, {solves} MPC solves")
    print(f"  without recording   {min(plain):7.2f} s  (runs: "
          f"{', '.join(f'{v:.2f}' for v in plain)})")
    print(f"  with recording      {min(recorded):7.2f} s  (runs: "
          f"{', '.join(f'{v:.2f}' for v in recorded)})")
    print(f"  ratio (wall)        {min(recorded) / min(plain):7.3f}   (goal <= 1.5)")
    print(f"  CPU time            {min(plain_cpu):7.2f} s without, {min(recorded_cpu):.2f} s "
          f"with recording: ratio {min(recorded_cpu) / min(plain_cpu):.3f}")
    print(f"  log                 {size / 1e6:7.2f} MB, {messages} messages")
    print(f"  recorder throughput {messages / seconds:9,.0f} messages/s wall, "
          f"{messages / cpu_seconds:,.0f} messages/s CPU (writing the run again: "
          f"{seconds:.2f} s wall, {cpu_seconds:.2f} s CPU)")


if __name__ == "__main__":
    main()
