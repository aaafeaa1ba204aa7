"""An FMU in its own process: the channel between a plant and its worker process.

With ``isolation = "process"`` an [`IsolatedPlant`][crm_cosim.cosim.isolated_plant.IsolatedPlant]
has its FMU loaded and stepped in a worker (``python -m crm_cosim.cosim.worker``), so an FMU
that aborts, segfaults, calls ``exit()`` or hangs ends the run with one line, not the
process.

The channel is built for the per-step loop:

* **values** live in one shared memory block (an anonymous ``memfd``, so nothing is left
  in ``/dev/shm`` whatever happens): two sequence numbers, ``t`` and ``h``, the inputs and
  the outputs.  The plant's ``inputs`` and ``outputs`` arrays *are* views on it, so a step
  copies nothing on this side;
* **synchronisation** is one byte per message over a pipe each way.  Each side first
  spins briefly on the other's sequence number (a fast step is answered before a process
  would even be woken), then blocks on the pipe.  The pipe also tells of death: when the
  worker dies, its end closes and the read returns at once; waiting for a reply has a
  timeout (``step_timeout``), after which the worker is killed;
* **everything else** (initialisation, FMU states, errors) is a pickled frame on the same
  pipes: it is not on the per-step path.

The worker runs in its own session (a Ctrl-C at the terminal reaches only the run, which
stops it in order), ignores SIGINT, and is killed by the kernel when this process dies
(``PR_SET_PDEATHSIG``; on Linux) or finds the pipe closed at its next request.
"""

from __future__ import annotations

import contextlib
import math
import mmap
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from crm_cosim import errors
from crm_cosim.cosim.plant import PlantTerminated
from crm_cosim.errors import PlantError

#: message codes (one byte each); a frame (``<I`` length + pickle) follows CALL, RESULT
#: and FAILED.  The worker quits after answering the call ``terminate``.
STEP, CALL = b"s", b"c"
DONE, RESULT, FAILED = b"k", b"r", b"e"

#: the shared block: int64 [request seq, reply seq], float64 [t, h], inputs, outputs
_SEQ_BYTES, _TIME_BYTES = 16, 16

#: how long each side spins before it blocks (seconds); 0 on a single CPU, where spinning
#: only delays the other side
def _usable_cpus() -> int:
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


SPIN_SECONDS = 50e-6 if _usable_cpus() > 1 else 0.0

#: how long a worker may take to finish after it was asked to quit
_QUIT_GRACE = 10.0

_CRASH_SIGNALS = {signal.SIGSEGV, signal.SIGABRT, signal.SIGBUS, signal.SIGFPE,
                  signal.SIGILL, signal.SIGTRAP, signal.SIGSYS}


def shared_block_size(n_in: int, n_out: int) -> int:
    """Bytes of the shared block for ``n_in`` inputs and ``n_out`` outputs."""
    return _SEQ_BYTES + _TIME_BYTES + 8 * (n_in + n_out)


def map_shared_block(buffer: Any, n_in: int, n_out: int
                     ) -> tuple[memoryview, memoryview, np.ndarray, np.ndarray]:
    """Views on a shared block: (sequence numbers, [t, h], inputs, outputs)."""
    view = memoryview(buffer)
    seq = view[:_SEQ_BYTES].cast("q")
    times = view[_SEQ_BYTES:_SEQ_BYTES + _TIME_BYTES].cast("d")
    start = _SEQ_BYTES + _TIME_BYTES
    inputs = np.frombuffer(buffer, dtype=np.float64, count=n_in, offset=start)
    outputs = np.frombuffer(buffer, dtype=np.float64, count=n_out, offset=start + 8 * n_in)
    return seq, times, inputs, outputs


def write_frame(fd: int, code: bytes, payload: Any) -> None:
    """Write ``code`` and a pickled ``payload`` as one frame."""
    data = pickle.dumps(payload, protocol=pickle.HIGHEST_PROTOCOL)
    write_all(fd, code + struct.pack("<I", len(data)) + data)


def write_all(fd: int, data: bytes) -> None:
    """``os.write`` until every byte is written."""
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def read_exactly(fd: int, n: int) -> bytes | None:
    """``n`` bytes from ``fd``, or ``None`` at end of file (the other side is gone)."""
    chunks, missing = [], n
    while missing:
        chunk = os.read(fd, missing)
        if not chunk:
            return None
        chunks.append(chunk)
        missing -= len(chunk)
    return b"".join(chunks)


def read_frame(fd: int) -> tuple[bool, Any]:
    """A frame's payload: ``(True, payload)``, or ``(False, None)`` at end of file."""
    header = read_exactly(fd, 4)
    if header is None:
        return False, None
    data = read_exactly(fd, struct.unpack("<I", header)[0])
    if data is None:
        return False, None
    return True, pickle.loads(data)


def error_payload(error: BaseException) -> tuple[str, str, Any]:
    """What crosses the channel of an error raised in the worker (a plant's
    `PlantTerminated` signal with its time and reason)."""
    if isinstance(error, PlantTerminated):
        return "PlantTerminated", error.reason, (error.plant, error.t)
    name = type(error).__name__ if isinstance(error, errors.CrmCosimError) else ""
    message = str(error) if name else f"{type(error).__name__}: {error}"
    return name, message, getattr(error, "call", None)


class WorkerChannel:
    """The main process's end of a plant worker: starts it, steps it, stops it.

    ``inputs`` and ``outputs`` are views on the shared block, allocated at construction
    (the orchestrator binds to them before the worker exists).  ``plant`` names the plant
    in error lines (``plant 'solver' crashed ...``) and, with ``fmu``, the worker in the
    process list.
    """

    def __init__(self, plant: str, fmu: Path, n_in: int, n_out: int,
                 step_timeout: float | None = None, init_timeout: float | None = None
                 ) -> None:
        self.plant = plant
        self.label = f"plant {plant!r}"
        self.fmu = Path(fmu).resolve()
        self.step_timeout = step_timeout
        #: seconds the worker's start and the plant's initialisation may take (``None``:
        #: no limit)
        self.init_timeout = init_timeout
        size = shared_block_size(n_in, n_out)
        if hasattr(os, "memfd_create"):
            self._block_fd = os.memfd_create("crm-cosim-plant", os.MFD_CLOEXEC)
        else:  # an unlinked temporary file: nothing named outlives the processes either
            handle = tempfile.TemporaryFile()
            self._block_fd = os.dup(handle.fileno())
            handle.close()
        os.ftruncate(self._block_fd, size)
        self._block = mmap.mmap(self._block_fd, size)
        self._seq, self._times, self.inputs, self.outputs = map_shared_block(
            self._block, n_in, n_out)
        self._process: subprocess.Popen[bytes] | None = None
        self._pid: int | None = None
        self._stderr: Any = None
        self._to_worker = self._from_worker = -1
        self._poller: Any = None
        self._busy = False  # a request is out and its reply not read: the stream is unusable
        self._killed_for: str | None = None
        self._count = 0
        #: the plant's time (after the last step or state restore), for error lines
        self.time = 0.0

    # -- life cycle --------------------------------------------------------------------

    @property
    def pid(self) -> int | None:
        """The process id of the worker (the last one, also after it ended; ``None``
        before `start`)."""
        return self._pid

    def start(self, spec: dict[str, Any], inputs: list[float], extract_to: str | None,
              t_start: float, text_inputs: list[Any] | None = None) -> None:
        """Start the worker, have it make the plant from ``spec`` (keyword arguments of
        `open_fmu_plant`), set its ``inputs`` (and
        ``text_inputs``), extract the FMU into ``extract_to`` and initialise it at
        ``t_start``."""
        if self._process is not None:
            raise PlantError(f"{self.label} already has a worker")
        self.time = t_start
        request_read, request_write = os.pipe()
        reply_read, reply_write = os.pipe()
        self._stderr = tempfile.TemporaryFile()
        package_root = str(Path(__file__).resolve().parents[2])
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(
            [package_root, *filter(None, [env.get("PYTHONPATH")])])
        command = [sys.executable, "-m", "crm_cosim.cosim.worker",
                   "--plant", self.plant, "--fmu", str(self.fmu), "--parent", str(os.getpid()),
                   "--fds", f"{request_read},{reply_write},{self._block_fd}",
                   "--size", f"{len(self.inputs)},{len(self.outputs)}"]
        try:
            self._process = subprocess.Popen(
                command, stdin=subprocess.DEVNULL, stderr=self._stderr, env=env,
                pass_fds=(request_read, reply_write, self._block_fd),
                start_new_session=True)
        except OSError as error:
            for fd in (request_read, request_write, reply_read, reply_write):
                os.close(fd)
            raise PlantError(f"{self.label}: cannot start its worker process: "
                             f"{error.strerror or error}") from None
        self._pid = self._process.pid
        os.close(request_read)
        os.close(reply_write)
        self._to_worker, self._from_worker = request_write, reply_read
        self._poller = select.poll()
        self._poller.register(reply_read, select.POLLIN | select.POLLHUP | select.POLLERR)
        self.call("initialize", spec, inputs, extract_to, t_start, text_inputs or [],
                  t=t_start, timeout=self.init_timeout, key="init_timeout")

    def close(self) -> None:
        """Stop the worker: ask it to terminate its FMU and quit, kill it when it does not
        (or when a request is still out), reap it, release the channel.  Idempotent."""
        process = self._process
        if process is not None:
            if process.poll() is None and not self._busy:
                with contextlib.suppress(OSError, PlantError):
                    self.call("terminate", t=self.time, timeout=_QUIT_GRACE)  # then it quits
            self._process = None
            try:
                process.wait(timeout=_QUIT_GRACE if not self._busy else 0.0)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        for fd in (self._to_worker, self._from_worker):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._to_worker = self._from_worker = -1
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()
            os.close(self._block_fd)  # the mapping lives on while the arrays do

    # -- requests ----------------------------------------------------------------------

    def step(self, t: float, h: float) -> None:
        """One communication step of the worker's plant (the inputs are in the block)."""
        seq, times = self._seq, self._times
        times[0] = t
        times[1] = h
        self._count += 1
        count = self._count
        seq[0] = count
        self._busy = True
        try:
            os.write(self._to_worker, STEP)
        except OSError:  # the worker is gone (killed between steps)
            raise self._death(t) from None
        deadline = time.perf_counter() + SPIN_SECONDS
        while seq[1] != count and time.perf_counter() < deadline:
            pass
        if seq[1] != count:
            self._wait(t, self.step_timeout)
        code = os.read(self._from_worker, 1)
        if code == DONE:
            self._busy = False
            self.time = t + h
            return
        try:
            self._answer(code, t)
        except PlantTerminated as stop:
            self.time = stop.t
            raise

    def call(self, name: str, *args: Any, t: float, timeout: float | None = -1.0,
             key: str = "step_timeout") -> Any:
        """Call the worker's plant method ``name`` with ``args`` and return its result;
        errors raised there are raised here (same class and message).  ``timeout``
        (seconds, ``None``: none; default: the step timeout; ``key`` names it in the
        error line) bounds the wait."""
        if self._process is None:
            raise PlantError(f"{self.label} has no worker (not initialised, or terminated)")
        self._count += 1
        self._seq[0] = self._count
        self._busy = True
        try:
            write_frame(self._to_worker, CALL, (name, args))
        except OSError:
            raise self._death(t) from None
        self._wait(t, self.step_timeout if timeout == -1.0 else timeout,
                   "its initialisation" if name == "initialize" else f"'{name}'", key)
        return self._answer(os.read(self._from_worker, 1), t)

    def _wait(self, t: float, timeout: float | None, doing: str = "its step",
              key: str = "step_timeout") -> None:
        """Block until the reply is readable (or the worker is gone), at most ``timeout``
        seconds (``None`` or ``math.inf``: no limit, else the setting ``key``); then kill
        the worker as hung in ``doing``."""
        if timeout is None or math.isinf(timeout):
            ready = self._poller.poll()
        else:
            ready = self._poller.poll(max(0, int(timeout * 1000)))
        if not ready:
            self._killed_for = (f"did not finish {doing} at t={t:.6g} within "
                                f"{timeout:g} s ({key})")
            self._process.kill()
            self._process.wait()
            raise self._death(t)

    def _answer(self, code: bytes, t: float) -> Any:
        if code in (RESULT, FAILED):
            complete, payload = read_frame(self._from_worker)
            if complete:
                self._busy = False
                if code == RESULT:
                    return payload
                if not payload[0]:  # not one of ours: a bug in the worker or the FMU glue
                    payload = ("", f"{self.label}: its worker raised {payload[1]}", payload[2])
                raise rebuild_error(payload)
        raise self._death(t)

    def _death(self, t: float) -> PlantError:
        """The error naming how the worker ended (it is gone or going)."""
        process = self._process
        try:
            status = process.wait(timeout=5.0)
        except subprocess.TimeoutExpired:  # the pipe closed but the process lives on
            process.kill()
            status = process.wait()
        if self._killed_for:
            what = self._killed_for + ": its worker was killed"
        elif status < 0:
            try:
                name = signal.Signals(-status).name
            except ValueError:
                name = f"signal {-status}"
            verb = "crashed" if -status in _CRASH_SIGNALS else "was killed"
            what = f"{verb} at t={t:.6g} ({name})"
        else:
            what = f"exited with status {status} at t={t:.6g}"
        tail = self._stderr_tail()
        error = PlantError(f"{self.label} {what}" + (f": {tail}" if tail else ""))
        error.call = "worker"
        self._busy = False
        return error

    def _stderr_tail(self) -> str:
        """The worker's last line on stderr (e.g. glibc's reason for an abort)."""
        if self._stderr is None:
            return ""
        with contextlib.suppress(OSError):
            self._stderr.seek(0, os.SEEK_END)
            size = self._stderr.tell()
            self._stderr.seek(max(0, size - 4096))
            lines = [line.strip() for line in
                     self._stderr.read().decode("utf-8", "replace").splitlines()]
            lines = [line for line in lines if line]
            return " ".join(lines[-1].split())[:300] if lines else ""
        return ""


def rebuild_error(payload: tuple[str, str, Any]) -> BaseException:
    """The worker's error, as the same class with the same message in this process."""
    name, message, call = payload
    if name == "PlantTerminated":
        plant, t = call
        return PlantTerminated(plant, t, message)
    cls = getattr(errors, name, None) if name else None
    if not (isinstance(cls, type) and issubclass(cls, errors.CrmCosimError)):
        cls = PlantError
    error = cls(message)
    if call is not None:
        error.call = call  # type: ignore[attr-defined]
    return error
