"""A sweep file: a base scenario and the values to vary, expanded into runs (pure).

```toml
name = "lorenz_training_time"
base = "../lorenz_fixed_point.toml"   # relative to this file
set = ["model.n_init=4"]              # fixed overrides of every run (as --set)
retries = 1                           # tries again of a run whose worker died

[grid]                                # every combination
"seeds.random_state" = [0, 1, 2]

[zip]                                 # equal-length lists, taken together
"phases.train.duration" = [5.0, 10.0, 20.0]
"phases.test.duration" = [5.0, 10.0, 20.0]

[random]                              # seeded samples
samples = 4
seed = 7
values = { "controller.R_u" = { log_uniform = [1e-4, 1e-2] } }

[[figures]]
x = "phases.train.duration"
y = ["models.model.test.test.mse", "models.model.fit_seconds"]
```

The runs are the product of the grid's combinations, the zip's rows and the random
samples (each part that is absent counts as one empty assignment).  Keys are the dotted
keys of ``--set``; values are any TOML value (integer, float, string, array, table).
"""

from __future__ import annotations

import itertools
import math
import os
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from crm_cosim.errors import UsageError


class SweepError(UsageError):
    """A sweep file that does not validate (exit code 2); the message names file and key."""


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Distribution(_Spec):
    """One random value: exactly one of ``uniform``, ``log_uniform`` (float bounds),
    ``integers`` (inclusive integer bounds) or ``choice`` (a list of values)."""

    uniform: tuple[float, float] | None = None
    log_uniform: tuple[float, float] | None = None
    integers: tuple[int, int] | None = None
    choice: list[Any] | None = None

    def model_post_init(self, _: Any) -> None:
        given = [k for k in ("uniform", "log_uniform", "integers", "choice")
                 if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of uniform, log_uniform, integers, choice")
        low_high = self.uniform or self.log_uniform or self.integers
        if low_high is not None and not low_high[0] <= low_high[1]:
            raise ValueError(f"{given[0]}: the lower bound {low_high[0]} is above the upper "
                             f"bound {low_high[1]}")
        if self.log_uniform is not None and not self.log_uniform[0] > 0:
            raise ValueError("log_uniform: the bounds must be > 0")
        if self.choice is not None and not self.choice:
            raise ValueError("choice: give at least one value")

    def draw(self, rng: np.random.Generator) -> Any:
        """One value."""
        if self.uniform is not None:
            return float(rng.uniform(*self.uniform))
        if self.log_uniform is not None:
            low, high = self.log_uniform
            return float(math.exp(rng.uniform(math.log(low), math.log(high))))
        if self.integers is not None:
            return int(rng.integers(self.integers[0], self.integers[1] + 1))
        return self.choice[int(rng.integers(len(self.choice)))]  # type: ignore[index]


class RandomSpec(_Spec):
    """``samples`` draws (seeded by ``seed``) of every key in ``values``."""

    samples: int = Field(gt=0)
    seed: int = 0
    values: dict[str, Distribution] = Field(min_length=1)


class FigureSpec(_Spec):
    """A figure of the results: the metrics ``y`` against the swept key ``x`` (one line
    per value of ``group``, another swept key, if given)."""

    x: str
    y: list[str] = Field(min_length=1)
    group: str | None = None
    title: str = ""


class SweepSpec(_Spec):
    """A validated sweep file (see the module docstring)."""

    name: str = Field(pattern=r"^[A-Za-z0-9_\-.]+$")
    base: str = Field(description="The base scenario, relative to the sweep file.")
    description: str = ""
    set: list[str] = []
    retries: int = Field(0, ge=0)
    grid: dict[str, list[Any]] = {}
    zip: dict[str, list[Any]] = {}
    random: RandomSpec | None = None
    figures: list[FigureSpec] = []
    source: str = ""

    @field_validator("grid", "zip")
    @classmethod
    def _non_empty_lists(cls, table: dict[str, list[Any]]) -> dict[str, list[Any]]:
        for key, values in table.items():
            if not values:
                raise ValueError(f"{key!r}: give at least one value")
        return table

    def model_post_init(self, _: Any) -> None:
        lengths = {len(v) for v in self.zip.values()}
        if len(lengths) > 1:
            sizes = ", ".join(f"{k} has {len(v)}" for k, v in self.zip.items())
            raise ValueError(f"zip: the lists must have one length ({sizes})")
        keys = list(self.grid) + list(self.zip) + list(self.random.values if self.random
                                                        else {})
        twice = sorted({k for k in keys if keys.count(k) > 1})
        if twice:
            raise ValueError(f"{', '.join(twice)}: varied in more than one of grid, zip, "
                             "random")
        for figure in self.figures:
            for key in (figure.x, figure.group):
                if key is not None and key not in keys:
                    raise ValueError(f"figures: {key!r} is not a swept key (swept: "
                                     f"{', '.join(keys) or 'none'})")

    @property
    def swept_keys(self) -> list[str]:
        """Every varied key, in the order grid, zip, random."""
        return list(self.grid) + list(self.zip) + list(self.random.values if self.random
                                                       else {})

    @property
    def base_path(self) -> Path:
        """The base scenario's path."""
        path = (Path(self.source).parent / self.base) if self.source else Path(self.base)
        return Path(os.path.normpath(path))

    def runs(self) -> list[dict[str, Any]]:
        """Every run's assignments ``{dotted key: value}``, in a fixed order."""
        grid = [dict(zip(self.grid, combo, strict=True))
                for combo in itertools.product(*self.grid.values())] if self.grid else [{}]
        zipped = [dict(zip(self.zip, row, strict=True)) for row in zip(*self.zip.values(),
                                                                       strict=True)] \
            if self.zip else [{}]
        if self.random is not None:
            rng = np.random.default_rng(self.random.seed)
            sampled = [{key: dist.draw(rng) for key, dist in self.random.values.items()}
                       for _ in range(self.random.samples)]
        else:
            sampled = [{}]
        return [{**a, **b, **c} for a in grid for b in zipped for c in sampled]


def _key_of(loc: Sequence[Any]) -> str:
    return ".".join(str(part) for part in loc if not str(part).startswith("function-"))


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and validate a sweep file; a problem is one `SweepError` line naming
    the file and the key."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SweepError(f"{path}: sweep file not found") from None
    except (OSError, UnicodeDecodeError) as error:
        raise SweepError(f"{path}: cannot read sweep file: {error}") from None
    except tomllib.TOMLDecodeError as error:
        raise SweepError(f"{path}: invalid TOML: {error}") from None
    data.setdefault("name", path.stem)
    if "source" in data:
        raise SweepError(f"{path}: unknown key 'source'")
    data["source"] = str(path)
    try:
        spec = SweepSpec.model_validate(data)
    except ValidationError as error:
        first = error.errors()[0]
        key = _key_of(first["loc"])
        message = first["msg"].removeprefix("Value error, ")
        if first["type"] == "extra_forbidden":
            message = f"unknown key {key.rsplit('.', 1)[-1]!r}"
            key = key.rsplit(".", 1)[0] if "." in key else ""
        raise SweepError(f"{path}: {key + ': ' if key else ''}{message}") from None
    if not spec.base_path.is_file():
        raise SweepError(f"{path}: base: scenario file not found: {spec.base_path}")
    return spec
