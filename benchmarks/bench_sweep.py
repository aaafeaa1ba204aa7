"""Speed-up of a sweep on two local workers against one, in one process.

Eight runs of the reference Lorenz scenario (``lorenz_fixed_point``: 25 s simulated, 500
MPC solves; each with another k-means seed) as one sweep on a LocalCluster of one worker,
then of two (``--repeat`` times each, alternately). Prints the best wall times, their ratio
(goal ≥ 1.7 on 2 cores) and the engine's overhead per run: the sweep's wall time minus the
runs' own wall times divided by the workers, per run (cluster start, shipping,
collecting). ``--short`` runs 3.5 s instead (there the fixed costs dominate).

    PYTHONPATH=. python benchmarks/bench_sweep.py [--runs 8] [--repeat 2] [--short]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from crm_cosim.sweep.engine import run_sweep
from crm_cosim.sweep.spec import load_sweep

ROOT = Path(__file__).resolve().parents[1]
SHORT = ["phases.train.duration=2.0", "phases.test.duration=1.0",
         "phases.control.duration=0.5", "model.n_init=2", "model.k_range=[2, 8]",
         "model.n_clusters=6"]


def sweep_file(folder: Path, runs: int, short: bool) -> Path:
    listed = ", ".join(f'"{item}"' for item in SHORT) if short else ""
    seeds = ", ".join(str(seed) for seed in range(runs))
    path = folder / "bench.toml"
    path.write_text(f'name = "bench"\nbase = "{ROOT / "scenarios" / "lorenz_fixed_point.toml"}"'
                    f'\nset = [{listed}]\n[grid]\n"seeds.random_state" = [{seeds}]\n')
    return path


def one_sweep(path: Path, workers: int, folder: Path) -> tuple[float, float]:
    """(wall time of the sweep, sum of the runs' own wall times)."""
    start = time.perf_counter()
    outcome = run_sweep(load_sweep(path), folder, workers=workers, progress=False)
    wall = time.perf_counter() - start
    assert all(row["status"] == "completed" for row in outcome.rows), outcome.rows
    return wall, sum(row["wall_time"] for row in outcome.rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=8)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--short", action="store_true")
    args = parser.parse_args()
    results: dict[int, list[tuple[float, float]]] = {1: [], 2: []}
    with tempfile.TemporaryDirectory() as work:
        path = sweep_file(Path(work), args.runs, args.short)
        for attempt in range(args.repeat):
            for workers in results:
                out = Path(work) / f"out-{workers}-{attempt}"
                results[workers].append(one_sweep(path, workers, out))
    simulated = 3.5 if args.short else 25.0
    print(f"{args.runs} Lorenz runs ({simulated:g} s simulated each), best of {args.repeat}:")
    best = {}
    for workers, measured in results.items():
        wall, own = min(measured)
        best[workers] = wall
        overhead = (wall - own / workers) / args.runs
        print(f"  {workers} worker{'s' if workers > 1 else ' '}: {wall:6.2f} s for the sweep, "
              f"runs {own:6.2f} s in all, engine overhead {overhead:5.2f} s per run")
    print(f"  speed-up two workers / one: {best[1] / best[2]:.2f} (goal ≥ 1.7)")


if __name__ == "__main__":
    main()
