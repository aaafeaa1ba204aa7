"""How an FMU's values travel: `ValueType`, one entry of a binding's type table, and
`ValueBlock`, the value references of variables of one type with one ctypes buffer
of that type, on which a plant's ``inputs``/``outputs`` arrays are views (so the FMI calls
read and write the plant's arrays directly, allocating nothing)."""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class ValueType:
    """How one FMI type is exchanged: its ctypes type and its FMI set/get functions
    (``counts_values``: the call takes the number of values after the buffer, as FMI 3's
    ``fmi3SetFloat64(instance, vrs, nvr, values, nValues)`` does)."""

    name: str
    ctype: Any
    setter: str
    getter: str
    counts_values: bool


class ValueBlock:
    """The value references of variables of one FMI type and one ctypes buffer of that
    type; `values` is a NumPy view on the buffer (a plant's ``inputs`` or
    ``outputs``).  `FMIBinding.bind` attaches the raw set/get calls."""

    def __init__(self, value_type: ValueType, references: Sequence[int]) -> None:
        self.type = value_type
        self.n = len(references)
        self.references = (ctypes.c_uint32 * self.n)(*references)
        self.buffer = (value_type.ctype * max(self.n, 1))()
        self.values: np.ndarray = np.ctypeslib.as_array(self.buffer)[: self.n]
        #: trailing arguments of the set/get calls (FMI 3: the number of values)
        self.tail: tuple[int, ...] = (self.n,) if value_type.counts_values else ()
        self.raw_set: Any = None
        self.raw_get: Any = None
