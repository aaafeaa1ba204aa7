"""Errors a user can cause.

Every exception derived from [`CrmCosimError`][crm_cosim.errors.CrmCosimError] carries a message
that is meant to be printed as a single line by the command-line interface (no traceback).  Code
that detects a user mistake raises one of these; everything else is a bug and may show a traceback.

One exit code per kind of mistake, the same in every command: 2 when the command line or an
input file is wrong (usage, a scenario or sweep file, an FMU or a log that is missing or
broken: fix the input and run again), 1 when the work itself failed (a plant, a model or a
controller during a run, a build, a write), 130 when the user stopped it.
"""

from __future__ import annotations


class CrmCosimError(Exception):
    """Base class for errors with a one-line, user-facing message."""

    exit_code: int = 1

    def one_line(self) -> str:
        """The message collapsed onto one line."""
        return " ".join(str(self).split())


def error_line(error: BaseException) -> str:
    """One line describing any exception: the message of a
    [`CrmCosimError`][crm_cosim.errors.CrmCosimError], else ``"<type>: <message>"`` (for events and
    summaries; a bug keeps its type name)."""
    if isinstance(error, CrmCosimError):
        return error.one_line()
    return f"{type(error).__name__}: {' '.join(str(error).split())}"


class UsageError(CrmCosimError):
    """Bad command-line usage or a bad scenario file (exit code 2)."""

    exit_code = 2


class ScenarioError(UsageError):
    """A scenario file that does not validate; the message names file, key and expectation."""


class FMUError(CrmCosimError):
    """A missing, broken or unusable FMU (an input file: exit code 2)."""

    exit_code = 2


class FMUBuildError(FMUError):
    """The built-in FMUs could not be built from their sources (exit code 1)."""

    exit_code = 1


class PlantError(CrmCosimError):
    """A plant failed during a run (FMU status error/fatal, NaN or Inf output, ...)."""


class ControllerError(CrmCosimError):
    """A controller raised during a run."""


class ModelError(CrmCosimError, ValueError):
    """A model file or model input that cannot be used."""


class LogError(CrmCosimError):
    """An MCAP log that cannot be written (the run's work failed: exit code 1)."""


class LogReadError(LogError):
    """An MCAP log that is missing or cannot be read (an input file: exit code 2)."""

    exit_code = 2


class ScenarioWarning(UserWarning):
    """A scenario that is valid but probably not what was meant (a controller no phase
    uses); the CLI prints it as one ``crm-cosim: warning:`` line on stderr."""


class RunInterrupted(CrmCosimError):  # noqa: N818 (public name of the contract)
    """The run was stopped by the user (Ctrl-C); exit code 130."""

    exit_code = 130
