"""Controlled vs unactuated plate flow, from a run's log (paper Fig. 5 quantities).

For the phases ``baseline`` (jet off) and ``control`` (CRM-MPC) of a plate scenario:
mean and variance of C_L and C_D, mean C_mu, the actuation frequency against the
shedding frequency, and the cluster residence (fraction of time and mean stay per visit)
under the run's fitted model.

Usage: ``PYTHONPATH=. python -m crm_cosim.runner.plate_compare logs/plate_high_lift-*.mcap``
(add ``--plot fig.png`` and/or ``--json out.json``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from crm_cosim.builtin.plate.analysis import shedding_statistics, upward_crossings
from crm_cosim.errors import CrmCosimError, LogError
from crm_cosim.model.base import is_cluster_model

PAPER = {
    "plate_high_lift": "paper (flexible plate DNS): +79 % mean C_L at C_mu = 0.0057",
    "plate_low_drag": "paper (flexible plate DNS): -10.74 % mean C_D at C_mu = 0.0019",
    "plate_hopping": "paper (flexible plate DNS): mean C_L kept, its variance raised",
}


def _window(t: np.ndarray, phases: list[tuple[str, float, float | None]], name: str
            ) -> np.ndarray:
    for phase, start, end in phases:
        if phase == name:
            stop = np.inf if end is None else end
            return (t > start + 1e-9) & (t <= stop + 1e-9)
    raise LogError(f"the log has no phase {name!r} (phases: "
                   f"{', '.join(p for p, _, _ in phases)})")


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


def window_statistics(t: np.ndarray, u: np.ndarray, X: np.ndarray, c_mu: np.ndarray,
                      labels: np.ndarray | None, n_clusters: int) -> dict[str, Any]:
    """Force, actuation and cluster statistics of one window (X = [C_L, C_L_dot, C_D])."""
    cl, cd = X[:, 0], X[:, 2]
    shed = shedding_statistics(t, cl, cd)
    crossings = upward_crossings(t, u) if np.ptp(u) > 1e-9 else np.array([])
    actuation = (len(crossings) - 1) / (crossings[-1] - crossings[0]) \
        if len(crossings) > 2 else 0.0
    stats: dict[str, Any] = {
        "duration": float(t[-1] - t[0]) if len(t) else 0.0,
        "cl_mean": float(cl.mean()), "cl_var": float(cl.var()),
        "cd_mean": float(cd.mean()), "cd_var": float(cd.var()),
        "c_mu_mean": float(c_mu.mean()), "u_mean": float(u.mean()),
        "u_rms": float(np.sqrt(np.mean(u**2))),
        "shedding_frequency": float(shed.strouhal),
        "actuation_frequency": float(actuation),
    }
    if labels is not None and len(t) > 1:
        stats["residence"] = residence(labels, float(t[1] - t[0]), n_clusters)
    return stats


def plate_comparison(replay: Any, plant: str = "plate", model: str = "model",
                     baseline: str = "baseline", control: str = "control") -> dict[str, Any]:
    """Baseline and control statistics and the relative changes, from a loaded replay."""
    if plant not in replay.data.arrays:
        raise LogError(f"the log has no plant {plant!r}")
    t, U, Y = replay.data.arrays[plant]
    inputs, outputs = replay.data.names[plant]
    try:
        X = np.column_stack([Y[:, outputs.index(n)] for n in ("C_L", "C_L_dot", "C_D")])
        u = U[:, inputs.index("u_jet")]
    except ValueError:
        raise LogError(f"plant {plant!r} lacks u_jet, C_L, C_L_dot or C_D") from None
    c_mu = Y[:, outputs.index("C_mu")] if "C_mu" in outputs else 2 * 0.0077 * u**2
    fitted = replay.models.get(model)
    n_clusters = int(getattr(fitted, "n_clusters", 0) or 0)
    result: dict[str, Any] = {"scenario": replay.scenario.name}
    for name in (baseline, control):
        mask = _window(t, replay.data.phases, name)
        labels = np.asarray(fitted.assign(X[mask]), dtype=int) if fitted is not None else None
        result[name] = window_statistics(t[mask], u[mask], X[mask], c_mu[mask], labels,
                                         n_clusters)
    b, c = result[baseline], result[control]
    result["change"] = {
        "cl_mean_percent": 100.0 * (c["cl_mean"] / b["cl_mean"] - 1.0),
        "cd_mean_percent": 100.0 * (c["cd_mean"] / b["cd_mean"] - 1.0),
        "cl_var_ratio": c["cl_var"] / b["cl_var"] if b["cl_var"] > 0 else float("nan"),
        "cd_var_ratio": c["cd_var"] / b["cd_var"] if b["cd_var"] > 0 else float("nan"),
    }
    if fitted is not None and is_cluster_model(fitted):
        centroids = np.asarray(fitted.centroids_)
        result["clusters"] = {"highest_lift": int(np.argmax(centroids[:, 0])),
                              "lowest_drag": int(np.argmin(centroids[:, 2])),
                              "centroids": centroids.tolist()}
    result["paper"] = PAPER.get(replay.scenario.name, "")
    return result


def format_comparison(result: dict[str, Any]) -> str:
    """A plain-text table of :func:`plate_comparison`."""
    b, c, d = result["baseline"], result["control"], result["change"]
    rows = [
        ("mean C_L", f"{b['cl_mean']:.4f}", f"{c['cl_mean']:.4f}",
         f"{d['cl_mean_percent']:+.2f} %"),
        ("var C_L", f"{b['cl_var']:.2e}", f"{c['cl_var']:.2e}", f"x{d['cl_var_ratio']:.2f}"),
        ("mean C_D", f"{b['cd_mean']:.4f}", f"{c['cd_mean']:.4f}",
         f"{d['cd_mean_percent']:+.2f} %"),
        ("var C_D", f"{b['cd_var']:.2e}", f"{c['cd_var']:.2e}", f"x{d['cd_var_ratio']:.2f}"),
        ("mean C_mu", f"{b['c_mu_mean']:.4f}", f"{c['c_mu_mean']:.4f}", ""),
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

    t, U, Y = replay.data.arrays[plant]
    inputs, outputs = replay.data.names[plant]
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for name, style in (("baseline", "k-"), ("control", "C3-")):
        mask = _window(t, replay.data.phases, name)
        tw = t[mask] - t[mask][0]
        axes[0].plot(tw, Y[mask, outputs.index("C_L")], style, lw=1, label=name)
        axes[1].plot(tw, Y[mask, outputs.index("C_D")], style, lw=1)
        axes[2].plot(tw, U[mask, inputs.index("u_jet")], style, lw=1)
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
    parser = argparse.ArgumentParser(prog="python -m crm_cosim.runner.plate_compare")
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
