"""How an FMU's values travel.

* `ValueType`: one entry of a binding's type table (an FMI type's ctypes type, its
  set/get functions and how a number becomes a value of it);
* `ValueBlock`: the value references of variables of one type, and one ctypes buffer
  of that type holding all their values (an array variable holds several);
* `SignalLayout`: a plant's ``inputs`` or ``outputs`` array of floats over its
  blocks.  When every variable is a floating-point one of 64 bits, the plant's array *is*
  the one block's buffer (the FMI calls read and write it directly, allocating nothing);
  otherwise the layout converts between the plant's floats and the blocks' typed buffers.

A plant's arrays hold every exchanged value as a float: Integer, Boolean and Enumeration
values are numbers there (``True`` is 1.0).  Writing a float to an integer type rounds it
to the nearest integer and clips it to the type's range; to a Boolean, a value that rounds
to 0 is false, any other true; a NaN or infinite value for an integer or Boolean type is an
error.  64-bit integers beyond 2**53 lose precision as floats.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from crm_cosim.cosim.naming import element_names
from crm_cosim.errors import PlantError


@dataclass(frozen=True)
class ValueType:
    """How one FMI type is exchanged: its ctypes type, its FMI set/get functions
    (``counts_values``: the call takes the number of values after the buffer, as FMI 3's
    ``fmi3SetFloat64(instance, vrs, nvr, values, nValues)`` does), and ``number``: what a
    value of it is in a plant's float array (``"float"``, ``"integer"``, ``"boolean"``)."""

    name: str
    ctype: Any
    setter: str
    getter: str
    counts_values: bool
    number: str = "float"

    @property
    def limits(self) -> tuple[float, float]:
        """The smallest and largest value of an integer type (as floats)."""
        bits = ctypes.sizeof(self.ctype) * 8
        signed = self.ctype(-1).value < 0
        low, high = (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1) if signed else (0, 2 ** bits - 1)
        # the largest float that converts without overflow (2**63 - 1 is not a float)
        top = float(high) if int(float(high)) <= high else float(np.nextafter(float(high), 0))
        return float(low), top


class ValueBlock:
    """The value references of variables of one FMI type and one ctypes buffer of that
    type; `values` is a NumPy view on the buffer.  ``sizes`` gives the number of
    values of each variable (1 for a scalar, the product of its dimensions for an array;
    default all 1).  `FMIBinding.bind` attaches the raw set/get calls."""

    def __init__(self, value_type: ValueType, references: Sequence[int],
                 sizes: Sequence[int] | None = None) -> None:
        self.type = value_type
        self.n_references = len(references)
        self.n = int(sum(sizes)) if sizes is not None else len(references)
        self.references = (ctypes.c_uint32 * max(self.n_references, 1))(*references)
        self.buffer = (value_type.ctype * max(self.n, 1))()
        self.values: np.ndarray = np.ctypeslib.as_array(self.buffer)[: self.n]
        #: trailing arguments of the set/get calls (FMI 3: the number of values)
        self.tail: tuple[int, ...] = (self.n,) if value_type.counts_values else ()
        self.raw_set: Any = None
        self.raw_get: Any = None


@dataclass(frozen=True)
class LayoutEntry:
    """One variable of a `SignalLayout`: its name, value reference, FMI type,
    shape (``()`` for a scalar) and whether it is a discrete-time variable."""

    name: str
    reference: int
    type: ValueType
    shape: tuple[int, ...] = ()
    discrete: bool = False

    @property
    def size(self) -> int:
        """The number of values (1 for a scalar)."""
        return math.prod(self.shape) if self.shape else 1


class SignalLayout:
    """A plant's float array (`values`) over the `ValueBlock` objects of its
    variables, one block per (type, discrete) pair, the values of each variable contiguous
    in the array and in model-description order of ``entries``.

    `direct` is true when the array is the one block's buffer (only 64-bit
    floating-point variables, all continuous or all discrete): `pack` and
    `unpack` then do nothing, and stepping such a plant costs what it always did.
    """

    def __init__(self, entries: Sequence[LayoutEntry], real: ValueType) -> None:
        self.entries = tuple(entries)
        groups: dict[tuple[str, bool], list[tuple[LayoutEntry, int]]] = {}
        offset = 0
        for entry in self.entries:
            groups.setdefault((entry.type.name, entry.discrete), []).append((entry, offset))
            offset += entry.size
        self.n = offset
        self.blocks: list[ValueBlock] = []
        self._positions: list[np.ndarray] = []
        for members in groups.values():
            value_type = members[0][0].type
            self.blocks.append(ValueBlock(value_type, [e.reference for e, _ in members],
                                          [e.size for e, _ in members]))
            self._positions.append(np.concatenate(
                [np.arange(start, start + e.size) for e, start in members]).astype(np.intp)
                if members else np.zeros(0, np.intp))
        self.direct = len(self.blocks) <= 1 and all(
            b.type.name == real.name for b in self.blocks)
        if self.direct and self.blocks:
            self.values: np.ndarray = self.blocks[0].values
        else:
            self.values = np.zeros(self.n)
        self.discrete_blocks = [b for b, (_, discrete) in zip(self.blocks, groups, strict=True)
                                if discrete]
        self.continuous_blocks = [b for b in self.blocks if b not in self.discrete_blocks]
        self._discrete_positions = np.concatenate(
            [p for b, p in zip(self.blocks, self._positions, strict=True)
             if b in self.discrete_blocks] or [np.zeros(0, np.intp)])
        names = self.names
        self._converters = [(block, positions, _packer(block, [names[i] for i in positions]))
                            for block, positions in zip(self.blocks, self._positions,
                                                        strict=True)]

    @property
    def names(self) -> tuple[str, ...]:
        """The name of each value: a scalar's own name, an array's elements as
        ``name[i]``, ``name[i,j]``, ... (1-based, row-major, as FMI 3 stores them)."""
        return tuple(name for entry in self.entries
                     for name in element_names(entry.name, entry.shape))

    def discrete_values(self) -> np.ndarray:
        """The discrete-time variables' values of `values` (a copy)."""
        return self.values[self._discrete_positions]

    def pack(self, plant: str) -> None:
        """Convert `values` into the blocks' buffers (before they are written), and put
        the converted values back into `values`: what a log records of the inputs is what
        the FMU got (an Int8 driven with 300 shows 127)."""
        if self.direct:
            return
        values = self.values
        for block, positions, packer in self._converters:
            packer(block, values[positions], plant)
            if block.type.number != "float":
                values[positions] = block.values

    def unpack(self) -> None:
        """Copy the blocks' buffers into `values` (after they were read)."""
        if self.direct:
            return
        values = self.values
        for block, positions, _ in self._converters:
            values[positions] = block.values


def _packer(block: ValueBlock, names: Sequence[str]) -> Any:
    """The conversion of a block's floats (the values of ``names``) into its buffer (see
    the module docstring)."""
    number = block.type.number
    if number == "float":
        def pack_float(block: ValueBlock, values: np.ndarray, plant: str) -> None:
            block.values[:] = values
        return pack_float

    low, high = block.type.limits if number == "integer" else (0.0, 1.0)

    def pack_integer(block: ValueBlock, values: np.ndarray, plant: str) -> None:
        finite = np.isfinite(values)
        if not finite.all():
            bad = int(np.argmin(finite))
            raise PlantError(f"plant {plant!r}: input {names[bad]!r} ({block.type.name}) "
                             f"cannot be set to {float(values[bad])!r}")
        rounded = np.rint(values)
        if number == "boolean":
            block.values[:] = rounded != 0
        else:
            block.values[:] = np.clip(rounded, low, high)
    return pack_integer


#: FMI types whose values are not numbers: they travel as Python objects (``str`` for a
#: String, ``bytes`` for an FMI 3 Binary) in a plant's ``text_inputs``/``text_outputs``
TEXT_TYPES = ("String", "Binary")


class TextLayout:
    """A plant's String and Binary variables (scalars): `values` is a list, one
    Python object per variable (``str`` or ``bytes``), in the order of ``entries``
    (``(name, value reference, FMI type)``); the binding reads and writes each type's
    value references in one call."""

    def __init__(self, entries: Sequence[tuple[str, int, str]]) -> None:
        self.entries = tuple(entries)
        self.names = tuple(name for name, _, _ in self.entries)
        self.values: list[Any] = ["" if kind == "String" else b""
                                  for _, _, kind in self.entries]
        #: per type: its value references and their positions in `values`
        self.groups = {kind: ([r for _, r, k in self.entries if k == kind],
                              [i for i, (_, _, k) in enumerate(self.entries) if k == kind])
                       for kind in TEXT_TYPES if any(k == kind for _, _, k in self.entries)}

    def __len__(self) -> int:
        return len(self.entries)
