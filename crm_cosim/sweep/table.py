"""A sweep's results table (Parquet and CSV), its figures, and reading it back."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from crm_cosim.errors import LogReadError

#: the columns every row has, first in the table
FIRST = ("index", "status", "error", "wall_time", "run_id", "log", "worker", "tries")


def _frame(rows: list[dict[str, Any]]) -> Any:
    import pandas as pd

    frame = pd.DataFrame(rows)
    swept = [c for c in frame.columns if c.startswith("set.")]
    rest = [c for c in frame.columns if c not in FIRST and c not in swept]
    return frame[[c for c in FIRST if c in frame.columns] + swept + rest]


def write_table(rows: list[dict[str, Any]], folder: Path) -> tuple[Path, Path]:
    """``results.parquet`` and ``results.csv`` in ``folder``: one row per run, every swept
    value (``set.<key>``), status, error line, wall time, log path, every summary metric."""
    frame = _frame(rows)
    table, csv = folder / "results.parquet", folder / "results.csv"
    # a column mixing numbers and text (a swept value of several types) is stored as text
    for column in frame.columns:
        kinds = {type(v) for v in frame[column] if v is not None and v == v}
        if len(kinds) > 1 and str in kinds:
            frame[column] = frame[column].map(lambda v: v if v is None else str(v))
    frame.to_parquet(table, index=False)
    frame.to_csv(csv, index=False)
    return table, csv


def write_figures(spec: Any, rows: list[dict[str, Any]], folder: Path) -> list[Path]:
    """One PNG per ``[[figures]]`` table of the sweep: each ``y`` against ``x`` (one line
    per ``group`` value), from the completed runs."""
    if not spec.figures:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    done = [row for row in rows if row["status"] == "completed"]
    paths = []
    for number, figure in enumerate(spec.figures):
        fig, axes = plt.subplots(len(figure.y), 1, figsize=(6.0, 2.6 * len(figure.y)),
                                 sharex=True, squeeze=False)
        groups = sorted({row.get(f"set.{figure.group}") for row in done}, key=str) \
            if figure.group else [None]
        for axis, metric in zip(axes[:, 0], figure.y, strict=True):
            for group in groups:
                points = sorted((row[f"set.{figure.x}"], row.get(metric)) for row in done
                                if group is None or row.get(f"set.{figure.group}") == group)
                points = [(x, y) for x, y in points
                          if isinstance(y, int | float) and math.isfinite(y)]
                if points:
                    label = f"{figure.group} = {group}" if figure.group else None
                    axis.plot(*zip(*points, strict=True), "o-", label=label)
            axis.set_ylabel(metric.rsplit(".", 2)[-1] if "." in metric else metric)
            axis.set_title(metric, fontsize=8, loc="left")
            if figure.group:
                axis.legend(fontsize=7)
        axes[-1, 0].set_xlabel(figure.x)
        fig.suptitle(figure.title or f"{spec.name}: against {figure.x}", fontsize=10)
        fig.tight_layout()
        path = folder / f"{spec.name}-{number}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def read_sweep(path: str | Path) -> Any:
    """A sweep's table as a pandas ``DataFrame`` (one row per run; the ``log`` column is
    each run's MCAP log, which [`crm_cosim.recording.read_log`][crm_cosim.recording.read_log]
    reads).  ``path`` is the sweep's folder, its ``results.parquet`` or its ``results.csv``."""
    import pandas as pd

    path = Path(path)
    if path.is_dir():
        path = path / "results.parquet" if (path / "results.parquet").exists() \
            else path / "results.csv"
    if not path.exists():
        raise LogReadError(f"sweep table not found: {path}")
    try:
        frame = pd.read_csv(path) if path.suffix == ".csv" else pd.read_parquet(path)
    except Exception as error:  # noqa: BLE001 - pyarrow and pandas raise many kinds
        raise LogReadError(f"{path} is not a sweep table: {' '.join(str(error).split())}"
                       ) from None
    if "run_id" not in frame.columns or "status" not in frame.columns:
        raise LogReadError(f"{path} is not a sweep table (no run_id/status columns)")
    frame["log"] = frame["log"].fillna("").astype(str)
    return frame


def describe_sweep(frame: Any) -> str:
    """A few lines on a sweep table: counts by status, and each run's swept values,
    status and wall time (for ``crm-cosim replay``)."""
    counts = frame["status"].value_counts().to_dict()
    lines = [f"sweep: {len(frame)} runs: "
             + ", ".join(f"{n} {status}" for status, n in sorted(counts.items()))]
    swept = [c for c in frame.columns if c.startswith("set.")]
    for _, row in frame.iterrows():
        values = ", ".join(f"{c[4:]}={row[c]}" for c in swept)
        line = f"  run {int(row['index'])}: {values or '(base)'}: {row['status']}, " \
               f"{float(row['wall_time']):.1f} s"
        if row["status"] != "completed" and isinstance(row["error"], str) and row["error"]:
            line += f": {row['error']}"
        lines.append(line)
    return "\n".join(lines)
