"""Controlled vs unactuated plate flow, from a run's log (paper Fig. 5 quantities).

For the phases ``baseline`` (jet off) and ``control`` (CRM-MPC) of a plate scenario:
mean and variance of C_L and C_D, mean C_mu, the actuation frequency against the
shedding frequency, and the cluster residence (fraction of time and mean stay per visit)
under the run's fitted model.  The figures are the run summary's signal statistics
(`crm_cosim.runner.signals`: the same samples, means, spreads and dominant
frequencies, the spectral peak of C_L and of u_jet) of the two phases, in the plate's
names; ``crm-cosim run`` prints them per controller against the unforced run.

Usage: ``python -m crm_cosim.plate.compare logs/plate_high_lift-*.mcap``
(add ``--plot fig.png`` and/or ``--json out.json``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from crm_cosim.model.base import is_cluster_model
from crm_cosim.runner.signals import signal_change, signal_statistics, window_samples

from ..errors import CrmCosimError, LogError

PAPER = {
    "plate_high_lift": "paper (flexible plate DNS): +79 % mean C_L at C_mu = 0.0057",
    "plate_low_drag": "paper (flexible plate DNS): -10.74 % mean C_D at C_mu = 0.0019",
    "plate_hopping": "paper (flexible plate DNS): mean C_L kept, its variance raised",
}


def _windows(phases: list[tuple[str, float, float | None]], name: str
             ) -> list[tuple[float, float]]:
    windows = [(start, np.inf if end is None else end) for phase, start, end in phases
               if phase == name]
    if not windows:
        raise LogError(f"the log has no phase {name!r} (phases: "
                       f"{', '.join(p for p, _, _ in phases)})")
    return windows


def residence(labels: np.ndarray, dt: float, n_clusters: int) -> dict[str, list[float]]:
    """Fraction of time in each cluster and mean duration of a stay (c/U) per cluster."""
    fraction = np.bincount(labels, minlength=n_clusters) / max(len(labels), 1)
    stays: list[list[int]] = [[] for _ in range(n_clusters)]
    if len(labels):
        run = 1
        for a, b in zip(labels[:-1], labels[1:], strict=True):
            if a == b:
                run += 1
            else:
                stays[a].append(run)
                run = 1
        stays[labels[-1]].append(run)
    mean_stay = [float(np.mean(s)) * dt if s else 0.0 for s in stays]
    return {"fraction": [float(f) for f in fraction], "mean_stay": mean_stay}


def window_statistics(signals: dict[str, Any]) -> dict[str, Any]:
    """The plate's view of one window's `signal_statistics`:
    mean and variance of C_L and C_D, mean nominal C_mu (the paper's (2 sigma/c)<u^2>/U^2)
    and mean injected C_mu (NaN without a ``C_mu`` / ``C_mu_injected`` output), mean and
    rms jet, shedding frequency (the dominant frequency of C_L) and actuation frequency
    (that of u_jet)."""
    outputs, jet = signals["outputs"], signals["inputs"]["u_jet"]
    return {
        "duration": signals["duration"],
        "cl_mean": outputs["C_L"]["mean"], "cl_var": outputs["C_L"]["std"] ** 2,
        "cd_mean": outputs["C_D"]["mean"], "cd_var": outputs["C_D"]["std"] ** 2,
        "c_mu_mean": outputs["C_mu"]["mean"] if "C_mu" in outputs else float("nan"),
        "c_mu_injected_mean": outputs["C_mu_injected"]["mean"] if "C_mu_injected" in outputs
        else float("nan"),
        "u_mean": jet["mean"], "u_rms": float(np.hypot(jet["mean"], jet["std"])),
        "shedding_frequency": outputs["C_L"]["frequency"],
        "actuation_frequency": jet["frequency"],
        "signals": signals,
    }


def plate_comparison(replay: Any, plant: str = "plate", model: str = "model",
                     baseline: str = "baseline", control: str = "control") -> dict[str, Any]:
    """Baseline and control statistics and the relative changes, from a loaded replay
    (the summary's signal statistics, `crm_cosim.runner.signals`, of both phases)."""
    if plant not in replay.data.arrays:
        raise LogError(f"the log has no plant {plant!r}")
    names = replay.data.names[plant]
    inputs, outputs = names
    features = ("C_L", "C_L_dot", "C_D")
    if "u_jet" not in inputs or any(n not in outputs for n in features):
        raise LogError(f"plant {plant!r} lacks u_jet, C_L, C_L_dot or C_D")
    columns = [outputs.index(n) for n in features]
    fitted = replay.models.get(model)
    n_clusters = int(getattr(fitted, "n_clusters", 0) or 0)
    result: dict[str, Any] = {"scenario": replay.scenario.name}
    for name in (baseline, control):
        parts = window_samples(replay.data.arrays[plant], _windows(replay.data.phases, name))
        result[name] = window_statistics(signal_statistics(parts, names, plant))
        t = np.concatenate([p[0] for p in parts])
        if fitted is not None and len(t) > 1:
            X = np.concatenate([p[1][:, columns] for p in parts])
            result[name]["residence"] = residence(np.asarray(fitted.assign(X), dtype=int),
                                                  float(t[1] - t[0]), n_clusters)
    b, c = result[baseline], result[control]
    change = signal_change(c["signals"], b["signals"])
    result["change"] = {
        "cl_mean_percent": change["C_L"]["mean_percent"],
        "cd_mean_percent": change["C_D"]["mean_percent"],
        "cl_var_ratio": change["C_L"]["std_ratio"] ** 2,
        "cd_var_ratio": change["C_D"]["std_ratio"] ** 2,
    }
    if fitted is not None and is_cluster_model(fitted):
        centroids = np.asarray(fitted.centroids_)
        result["clusters"] = {"highest_lift": int(np.argmax(centroids[:, 0])),
                              "lowest_drag": int(np.argmin(centroids[:, 2])),
                              "centroids": centroids.tolist()}
    result["paper"] = PAPER.get(replay.scenario.name, "")
    return result


def format_comparison(result: dict[str, Any]) -> str:
    """A plain-text table of `plate_comparison`."""
    b, c, d = result["baseline"], result["control"], result["change"]
    rows = [
        ("mean C_L", f"{b['cl_mean']:.4f}", f"{c['cl_mean']:.4f}",
         f"{d['cl_mean_percent']:+.2f} %"),
        ("var C_L", f"{b['cl_var']:.2e}", f"{c['cl_var']:.2e}", f"x{d['cl_var_ratio']:.2f}"),
        ("mean C_D", f"{b['cd_mean']:.4f}", f"{c['cd_mean']:.4f}",
         f"{d['cd_mean_percent']:+.2f} %"),
        ("var C_D", f"{b['cd_var']:.2e}", f"{c['cd_var']:.2e}", f"x{d['cd_var_ratio']:.2f}"),
        ("mean C_mu (nominal)", f"{b['c_mu_mean']:.4f}", f"{c['c_mu_mean']:.4f}", ""),
        ("mean C_mu (injected)", f"{b['c_mu_injected_mean']:.4f}",
         f"{c['c_mu_injected_mean']:.4f}", ""),
        ("shedding freq [U/c]", f"{b['shedding_frequency']:.3f}",
         f"{c['shedding_frequency']:.3f}", ""),
        ("actuation freq [U/c]", "-", f"{c['actuation_frequency']:.3f}", ""),
    ]
    lines = [f"plate comparison ({result['scenario']}): baseline vs control, "
             f"{c['duration']:.1f} c/U each",
             f"  {'':22s}{'baseline':>12s}{'control':>12s}{'change':>12s}"]
    lines += [f"  {name:22s}{x:>12s}{y:>12s}{z:>12s}" for name, x, y, z in rows]
    if "residence" in b and "residence" in c:
        fb = " ".join(f"{v:.2f}" for v in b["residence"]["fraction"])
        fc = " ".join(f"{v:.2f}" for v in c["residence"]["fraction"])
        lines += [f"  residence baseline    {fb}", f"  residence control     {fc}"]
    if "clusters" in result:
        lines.append(f"  highest-lift cluster {result['clusters']['highest_lift']}, "
                     f"lowest-drag cluster {result['clusters']['lowest_drag']}")
    if result.get("paper"):
        lines.append(f"  {result['paper']}")
    return "\n".join(lines)


def plot_comparison(replay: Any, result: dict[str, Any], path: str | Path,
                    plant: str = "plate") -> Path:
    """C_L, C_D and u_jet of baseline and control, overlaid on a common window time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    inputs, outputs = replay.data.names[plant]
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for name, style in (("baseline", "k-"), ("control", "C3-")):
        parts = window_samples(replay.data.arrays[plant], _windows(replay.data.phases, name))
        t, Y, U = (np.concatenate([p[i] for p in parts]) for i in range(3))
        tw = t - t[0]
        axes[0].plot(tw, Y[:, outputs.index("C_L")], style, lw=1, label=name)
        axes[1].plot(tw, Y[:, outputs.index("C_D")], style, lw=1)
        axes[2].plot(tw, U[:, inputs.index("u_jet")], style, lw=1)
    axes[0].set_ylabel("C_L")
    axes[1].set_ylabel("C_D")
    axes[2].set_ylabel("u_jet / U")
    axes[2].set_xlabel("time in window [c/U]")
    axes[0].legend(loc="upper right")
    d = result["change"]
    axes[0].set_title(f"{result['scenario']}: mean C_L {d['cl_mean_percent']:+.1f} %, "
                      f"mean C_D {d['cd_mean_percent']:+.1f} %, "
                      f"C_mu {result['control']['c_mu_mean']:.4f}")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    """Command line: print (and optionally plot / save) the comparison of a run's log."""
    parser = argparse.ArgumentParser(prog="python -m crm_cosim.plate.compare")
    parser.add_argument("log")
    parser.add_argument("--plot")
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    from crm_cosim.runner.replay import load_replay

    try:
        replay = load_replay(args.log)
        result = plate_comparison(replay)
    except CrmCosimError as error:
        print(f"crm-cosim: error: {error.one_line()}", file=sys.stderr)
        return error.exit_code
    print(format_comparison(result))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    if args.plot:
        print(f"plot: {plot_comparison(replay, result, args.plot)}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
