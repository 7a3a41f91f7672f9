"""Errors that are part of the interface (design principle 8).

Every failure a user can cause or meet is one of these, with a message that
names the file, element, component, variable and time as they apply.  The CLI
prints the message (no traceback) and exits with :attr:`AicoError.exit_code`:

* 2: :class:`UserError` - a mistake in the command, an SSD, a parameter or a
  file the user gave (including an FMU's own refusal of a parameter value);
* 1: :class:`SimulationError` - the simulation itself failed (an FMU error
  during a step, a NaN or Inf output); the results recorded up to the failure
  travel with the exception in :attr:`SimulationError.result` and are written
  to disk;
* 1: any other exception is an internal error and is shown with a traceback.
"""
from __future__ import annotations


class AicoError(Exception):
    """Base of all expected errors; ``exit_code`` is what the CLI returns."""

    exit_code = 1


class UserError(AicoError):
    """The input is wrong: a file, an SSD, a parameter, a command-line option."""

    exit_code = 2


class SimulationError(AicoError):
    """The co-simulation failed while running.

    ``result`` holds the recorded rows up to the last complete step (a
    structured array, possibly empty), ``time`` the simulation time of the
    failure, ``component`` and ``variable`` what failed where known.
    """

    exit_code = 1

    def __init__(self, message: str, *, time: float | None = None, component: str | None = None,
                 variable: str | None = None, result=None):
        super().__init__(message)
        self.time = time
        self.component = component
        self.variable = variable
        self.result = result


class BuildError(UserError):
    """A facade or loop cannot be built (duplicate names, invalid SSD, ...)."""
