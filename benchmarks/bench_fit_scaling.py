"""Fit time and peak memory of the CRM as K grows: the factored library pruning vs the full QR.

Fits the reference CRM (pinv, p = 2, λ = 0, seeded k-means, one thread) on the Lorenz
training data at K = 5, 10, 20, 40 with ``qr_method="auto"`` (the factored pruning) and
``qr_method="full"`` (the pivoted QR of the whole T × C(3K+3, 2) library, the reference),
alternately in this process, and checks that both keep the same columns and give the same
coefficients.  Peak memory is measured in a fresh subprocess per case: the tracemalloc peak
of the fit (numpy's arrays included) and the process's maximum resident set.  Then times the
K-selection curve (K = 2…20, ten k-means restarts each) as it was (the thread limit and the
total variance per K) and as it is now, and checks that the curves are identical.

    PYTHONPATH=. python benchmarks/bench_fit_scaling.py                 # full QR up to K = 40
    PYTHONPATH=. python benchmarks/bench_fit_scaling.py --skip-full-above 20
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
import tracemalloc

import numpy as np

from crm_cosim.model import ClusterRegressionModel
from crm_cosim.model._checks import thread_limit
from crm_cosim.model.selection import (
    ClusterSelection,
    _kmeans,
    _normalized,
    bic,
    cluster_selection,
    f_ratio,
)
from crm_cosim.reference import lorenz_reference_data

K_VALUES = (5, 10, 20, 40)


def fit(data, K: int, method: str) -> tuple[ClusterRegressionModel, float]:
    start = time.perf_counter()
    model = ClusterRegressionModel(n_clusters=K, qr_method=method).fit(
        data.X_train, data.U_train, data.t_train)
    return model, time.perf_counter() - start


def warm_up(data) -> None:
    """Imports and first-call costs (scikit-learn, threadpoolctl, LAPACK) are not timed."""
    n = 2001
    for method in ("auto", "full"):
        ClusterRegressionModel(n_clusters=3, n_init=1, qr_method=method).fit(
            data.X_train[:n], data.U_train[:n], data.t_train[:n])


def measure_memory(K: int, method: str) -> dict[str, float]:
    """Run one fit in a fresh interpreter; its tracemalloc peak and max RSS in MB."""
    out = subprocess.run([sys.executable, __file__, "--memory", str(K), method],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def max_rss() -> float:
    """This process's peak resident set in MB.  Linux's ``ru_maxrss`` survives fork and
    exec (a child starts with its parent's), so the image's own ``VmHWM`` is read there."""
    try:
        with open("/proc/self/status") as status:
            line = next(line for line in status if line.startswith("VmHWM:"))
        return int(line.split()[1]) / 1024
    except (OSError, StopIteration):
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def memory_child(K: int, method: str) -> None:
    data = lorenz_reference_data()
    warm_up(data)
    rss_before = max_rss()
    tracemalloc.start()
    fit(data, K, method)
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    print(json.dumps({"peak": peak, "rss": max_rss(), "rss_before": rss_before}))


def old_curve(X: np.ndarray, ks: range) -> ClusterSelection:
    """cluster_selection as it was: thread limit and J_T per K (for the timing only)."""
    Xn = _normalized(X, True)
    ratios, bics, inertias = [], [], []
    for K in ks:
        with thread_limit(1):
            km = _kmeans(Xn, K, 0, 10)
        ratios.append(f_ratio(Xn, km.labels_, km.cluster_centers_))
        bics.append(bic(Xn, km.labels_, K))
        inertias.append(float(km.inertia_))
    return ClusterSelection(list(ks), ratios, bics, inertias)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skip-full-above", type=int, default=40, metavar="K",
                        help="run the full-QR reference only for K up to this (default 40)")
    parser.add_argument("--repeat", type=int, default=3,
                        help="best of this many fits of each case under 20 s (default 3)")
    parser.add_argument("--no-memory", action="store_true", help="skip the subprocesses")
    parser.add_argument("--no-curve", action="store_true", help="skip the K-selection curve")
    parser.add_argument("--memory", nargs=2, metavar=("K", "METHOD"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.memory:
        memory_child(int(args.memory[0]), args.memory[1])
        return

    data = lorenz_reference_data()
    warm_up(data)
    print(f"Lorenz training data: {data.t_train.size} samples; CRM pinv, p = 2, one thread; "
          f"fit time best of {args.repeat} (one fit if over 20 s); peak = tracemalloc peak "
          f"of the fit, max RSS = of its whole process (about {max_rss():.0f} MB here before "
          f"any fit)\n")
    print("| K | library columns | kept | full QR fit [s] | factored fit [s] | speed-up "
          "| full peak [MB] | factored peak [MB] | full / factored max RSS [MB] "
          "| same columns | max coefficient difference (relative) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for K in K_VALUES:
        methods = ("auto", "full") if K <= args.skip_full_above else ("auto",)
        best = dict.fromkeys(methods, float("inf"))
        models = {}
        for _ in range(args.repeat):  # alternately: the machine is shared
            for method in methods:
                if best[method] > 20.0 and method in models:
                    continue
                models[method], elapsed = fit(data, K, method)
                best[method] = min(best[method], elapsed)
        memory = {} if args.no_memory else {m: measure_memory(K, m) for m in methods}
        new = models["auto"]
        row = [str(K), str(new.n_library_terms_), str(new.kept_columns_.size)]
        if "full" in models:
            old = models["full"]
            same = bool(np.array_equal(old.kept_columns_, new.kept_columns_))
            diff = (np.max(np.abs(new.coefficients_ - old.coefficients_))
                    / np.max(np.abs(old.coefficients_))) if same else float("nan")
            row += [f"{best['full']:.2f}", f"{best['auto']:.3f}",
                    f"{best['full'] / best['auto']:.0f}×"]
        else:
            same, diff = None, None
            row += ["-", f"{best['auto']:.3f}", "-"]
        peak = {m: memory[m]["peak"] for m in memory}
        rss = {m: memory[m]["rss"] for m in memory}
        row += [f"{peak['full']:.0f}" if "full" in peak else "-",
                f"{peak['auto']:.1f}" if "auto" in peak else "-",
                " / ".join(f"{rss[m]:.0f}" if m in rss else "-" for m in ("full", "auto")),
                "-" if same is None else ("yes" if same else "NO"),
                "-" if diff is None else f"{diff:.1e}"]
        print("| " + " | ".join(row) + " |", flush=True)

    if args.no_curve:
        return
    ks = range(2, 21)
    old_best = new_best = float("inf")
    for _ in range(args.repeat):
        start = time.perf_counter()
        before = old_curve(data.X_train, ks)
        old_best = min(old_best, time.perf_counter() - start)
        start = time.perf_counter()
        after = cluster_selection(data.X_train, ks)
        new_best = min(new_best, time.perf_counter() - start)
    print(f"\nK-selection curve K = 2…20 (10 restarts each), best of {args.repeat}: "
          f"before {old_best:.2f} s, now {new_best:.2f} s (ratio {old_best / new_best:.2f}); "
          f"identical curve: {before == after}")


if __name__ == "__main__":
    main()
