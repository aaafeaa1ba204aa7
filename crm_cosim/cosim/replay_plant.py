"""A recorded log (CSV: a time column, then value columns) replayed as a plant, open loop:
its outputs are the recorded values at each communication point and do not respond to
its inputs."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from crm_cosim.cosim.plant import Plant
from crm_cosim.errors import PlantError


class ReplayPlant(Plant):
    """Replays a recorded log (CSV: a time column plus value columns) as plant outputs.

    Open loop: the outputs are the recording, linearly interpolated at the communication
    times, whatever the inputs are.  ``inputs`` may name input channels a controller
    writes (they are accepted and observed but have no effect), so that a closed-loop
    pipeline can run against a recording.  Times outside the recording are an error.

    Args:
        source: the CSV file: a header line, then one row of numbers per sample.
        name: the plant's name.
        outputs: the value columns to replay, in this order (default: every column but the
            time).
        inputs: names of input channels that are accepted and ignored.
        time_column: the time column's name (default: the first column).
    """

    def __init__(self, source: str | Path, name: str = "replay", *,
                 outputs: Sequence[str] | None = None, inputs: Sequence[str] = (),
                 time_column: str | None = None) -> None:
        self.path = Path(source).expanduser()
        header, data = _read_csv(self.path)
        time_name = time_column or header[0]
        if time_name not in header:
            raise PlantError(f"{self.path}: no time column named {time_name!r}; columns: "
                             f"{', '.join(header)}")
        time_index = header.index(time_name)
        value_names = [h for h in header if h != time_name]
        selected = list(outputs) if outputs is not None else value_names
        for column in selected:
            if column not in value_names:
                raise PlantError(f"{self.path}: no column named {column!r}; columns: "
                                 f"{', '.join(value_names) or '(none)'}")
        self._t = data[:, time_index].copy()
        if self._t.size < 2:
            raise PlantError(f"{self.path}: needs at least two rows of samples")
        if np.any(np.diff(self._t) <= 0):
            row = int(np.argmax(np.diff(self._t) <= 0)) + 3  # header is line 1
            raise PlantError(f"{self.path}: line {row}: time must increase strictly")
        self._values = np.ascontiguousarray(data[:, [header.index(c) for c in selected]])
        self.name = name
        self.input_names = tuple(inputs)
        self.output_names = tuple(selected)
        self.description = (f"open-loop replay of {self.path.name} "
                            f"(t in [{self._t[0]:g}, {self._t[-1]:g}]; outputs do not "
                            f"respond to inputs)")
        self.inputs = np.zeros(len(self.input_names))
        self.outputs = np.zeros(len(self.output_names))
        self._scratch = np.zeros(len(self.output_names))
        self._index = 0

    def _sample(self, t: float) -> None:
        times = self._t
        tolerance = 1e-9 * max(1.0, abs(t))
        if t < times[0] - tolerance or t > times[-1] + tolerance:
            raise PlantError(f"plant {self.name!r}: t={t:.6g} is outside the recording "
                             f"{self.path.name} (t in [{times[0]:g}, {times[-1]:g}])")
        i = self._index
        if not (times[i] <= t):
            i = 0
        last = times.size - 2
        while i < last and times[i + 1] <= t:
            i += 1
        self._index = i
        # a time within rounding of a recorded one (t + h is not always the grid time
        # t_start + k h the log was written at) gives the recorded values exactly
        if t - times[i] <= tolerance:
            self.outputs[:] = self._values[i]
        elif times[i + 1] - t <= tolerance:
            self.outputs[:] = self._values[i + 1]
        else:
            weight = (t - times[i]) / (times[i + 1] - times[i])
            np.multiply(self._values[i], 1.0 - weight, out=self.outputs)
            np.multiply(self._values[i + 1], weight, out=self._scratch)
            self.outputs += self._scratch

    def initialize(self, t_start: float) -> None:
        """Sample the recording at ``t_start``."""
        self._index = 0
        self._sample(t_start)

    def step(self, t: float, h: float) -> None:
        """Sample the recording at ``t + h`` (inputs are ignored: open loop)."""
        self._sample(t + h)


def _read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    if not path.is_file():
        raise PlantError(f"replay log not found: {path}")
    rows: list[list[float]] = []
    with path.open(newline="") as handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if not header:
            raise PlantError(f"{path}: empty file (expected a header row: time, columns...)")
        header = [h.strip() for h in header]
        for line_number, row in enumerate(reader, start=2):
            if not row or all(not cell.strip() for cell in row):
                continue
            if len(row) != len(header):
                raise PlantError(f"{path}: line {line_number}: {len(row)} values, header has "
                                 f"{len(header)} columns")
            try:
                rows.append([float(cell) for cell in row])
            except ValueError:
                raise PlantError(f"{path}: line {line_number}: not a number in "
                                 f"{row!r}") from None
    if not rows:
        raise PlantError(f"{path}: no data rows")
    return header, np.asarray(rows, dtype=float)
