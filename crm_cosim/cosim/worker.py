"""The worker process of an isolated plant: ``python -m crm_cosim.cosim.worker ...``.

Started by `WorkerChannel`, never by hand.  It makes the
in-process plant of an [`IsolatedPlant`][crm_cosim.cosim.isolated_plant.IsolatedPlant] with
[`open_fmu_plant`][crm_cosim.cosim.fmu_plant.open_fmu_plant] from the arguments it is sent (the same
FMU and settings, ``isolation = "none"``), then answers requests until it is told to
terminate or its parent is gone.  It leaves by ``os._exit``: no exit handler of a loaded
FMU library runs (PythonFMU's write into freed memory at exit, see
`crm_cosim.cosim.pythonfmu`), and its FMU was terminated before.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import mmap
import os
import signal
import sys
import time
import traceback
from typing import Any

from crm_cosim.cosim.isolation import (
    CALL,
    DONE,
    FAILED,
    RESULT,
    SPIN_SECONDS,
    STEP,
    error_payload,
    map_shared_block,
    read_frame,
    shared_block_size,
    write_frame,
)

_PR_SET_PDEATHSIG = 1


def _die_with_parent(parent: int) -> None:
    """Have the kernel kill this process when its parent dies (Linux), and leave now if
    it already has."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: the closed pipe still ends the worker
        pass
    if os.getppid() != parent:
        os._exit(0)


class _Served:
    """The plant and the FMU states the worker holds for its parent (by number)."""

    def __init__(self) -> None:
        self.plant: Any = None
        self.states: dict[int, Any] = {}
        self._next_state = 1

    def initialize(self, spec: dict[str, Any], inputs: list[float], extract_to: str | None,
                   t_start: float, text_inputs: list[Any]) -> None:
        from crm_cosim.cosim.fmu_plant import open_fmu_plant

        self.plant = open_fmu_plant(**spec)
        self.plant.inputs[:] = inputs
        self.plant.text_inputs[:] = text_inputs
        self.plant.extract_to = extract_to
        self.plant.initialize(t_start)

    def set_text_inputs(self, values: list[Any]) -> None:
        self.plant.text_inputs[:] = values  # written at the next step

    def text_outputs(self) -> list[Any]:
        return list(self.plant.text_outputs)

    def get_state(self) -> int:
        number, self._next_state = self._next_state, self._next_state + 1
        self.states[number] = self.plant.get_state()
        return number

    def set_state(self, number: int, t: float) -> None:
        self.plant.set_state(self.states[number], t)

    def free_state(self, number: int) -> None:
        self.plant.free_state(self.states.pop(number))

    def serialize_state(self, number: int) -> bytes:
        return self.plant.serialize_state(self.states[number])

    def deserialize_state(self, data: bytes) -> int:
        number, self._next_state = self._next_state, self._next_state + 1
        self.states[number] = self.plant.deserialize_state(data)
        return number

    def terminate(self) -> None:
        if self.plant is not None:
            self.plant.terminate()


def _copies(plant: Any, inputs: Any, outputs: Any) -> tuple[tuple[int, int, int], ...]:
    """``memmove`` arguments: block inputs -> plant inputs, plant outputs -> block outputs,
    and for a plant that converts its inputs (integer or Boolean variables) its inputs as
    converted -> block inputs, so the parent sees what the FMU got."""
    copies = ((plant.inputs.ctypes.data, inputs.ctypes.data, inputs.nbytes),
              (outputs.ctypes.data, plant.outputs.ctypes.data, outputs.nbytes))
    layout = getattr(plant, "_input_layout", None)
    if layout is not None and not layout.direct:
        copies += ((inputs.ctypes.data, plant.inputs.ctypes.data, inputs.nbytes),)
    return copies


def serve(request_fd: int, reply_fd: int, block_fd: int, n_in: int, n_out: int) -> None:
    """Answer requests until ``terminate`` or the end of the request pipe."""
    block = mmap.mmap(block_fd, shared_block_size(n_in, n_out))
    seq, times, inputs, outputs = map_shared_block(block, n_in, n_out)
    served = _Served()
    answered = 0
    perf_counter = time.perf_counter
    memmove = ctypes.memmove
    bound: Any = None
    converts = False
    while True:
        deadline = perf_counter() + SPIN_SECONDS
        while seq[0] == answered and perf_counter() < deadline:
            pass
        code = os.read(request_fd, 1)
        if not code:
            break  # the parent is gone
        answered = seq[0]
        if code == STEP:
            plant = served.plant
            try:
                if bound is None:  # the copies of the hot path, as raw memory moves
                    bound = _copies(plant, inputs, outputs)
                    converts = len(bound) > 2
                memmove(*bound[0])
                plant.step(times[0], times[1])
                memmove(*bound[1])
                if converts:  # the inputs as the FMU got them (integers, Booleans)
                    memmove(*bound[2])
            except BaseException as error:  # noqa: BLE001 - every failure goes back
                outputs[:] = plant.outputs
                seq[1] = answered
                write_frame(reply_fd, FAILED, error_payload(error))
                continue
            seq[1] = answered
            os.write(reply_fd, DONE)
            continue
        if code != CALL:
            break
        complete, payload = read_frame(request_fd)
        if not complete:
            break
        name, args = payload
        try:
            result = getattr(served, name)(*args)
            if served.plant is not None:
                outputs[:] = served.plant.outputs
        except BaseException as error:  # noqa: BLE001 - every failure goes back
            if served.plant is not None:
                outputs[:] = served.plant.outputs
            seq[1] = answered
            write_frame(reply_fd, FAILED, error_payload(error))
            if name == "terminate":
                break
            continue
        seq[1] = answered
        write_frame(reply_fd, RESULT, result)
        if name == "terminate":
            break


def main(argv: list[str] | None = None) -> None:
    """The worker's entry point (see the module docstring)."""
    parser = argparse.ArgumentParser(prog="crm_cosim.cosim.worker",
                                     description="worker process of an isolated plant")
    parser.add_argument("--plant", required=True, help="the plant it serves (for ps)")
    parser.add_argument("--fmu", required=True, help="the FMU it loads (for ps)")
    parser.add_argument("--parent", type=int, required=True, help="the parent's pid")
    parser.add_argument("--fds", required=True, help="request, reply and block fds")
    parser.add_argument("--size", required=True, help="number of inputs and outputs")
    args = parser.parse_args(argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when to stop
    _die_with_parent(args.parent)
    request_fd, reply_fd, block_fd = (int(x) for x in args.fds.split(","))
    n_in, n_out = (int(x) for x in args.size.split(","))
    status = 0
    try:
        serve(request_fd, reply_fd, block_fd, n_in, n_out)
    except BrokenPipeError:  # the parent went away mid-answer
        pass
    except BaseException:  # a bug here: its traceback is the parent's error line's tail
        traceback.print_exc()
        status = 1
    with contextlib.suppress(Exception):
        sys.stdout.flush()
        sys.stderr.flush()
    os._exit(status)


if __name__ == "__main__":
    main()
