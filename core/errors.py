"""The DominoError family: user-facing failures whose messages say what to change.

Operators catch only these (report ERROR, return {'CANCELLED'}); the CLI prints them on
one line and exits with ``exit_code``. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations


class DominoError(Exception):
    """Base class. ``exit_code`` is the CLI exit code (docs/promises.md)."""

    exit_code = 1


class InputError(DominoError):
    """Bad usage or a bad input file: names the file, the field and what to change (exit 2)."""

    exit_code = 2

    def __init__(self, message: str, *, path: str | None = None, field: str | None = None):
        self.path = path
        self.field = field
        prefix = ""
        if path:
            prefix += f"{path}: "
        if field:
            prefix += f"field '{field}': "
        super().__init__(prefix + message)


class GridNotFoundError(DominoError):
    """The grid finder could not find the requested grid (exit 1)."""


class CalibrationError(DominoError):
    """A solve failed or the data cannot determine the camera (exit 1)."""


class DegenerateViewError(CalibrationError):
    """The view geometry cannot determine the parameters (e.g. frontal target)."""


class AmbiguityError(CalibrationError):
    """Several solutions fit equally well; the message names them and how to decide."""


class PlanningError(DominoError):
    """A site cannot be planned as asked (exit 1)."""


class OutputError(DominoError):
    """An output cannot be written (disk full, permissions, a path too long): names the path (exit 1).

    Raised when the work is done and its results cannot be stored; the outputs of the run are
    then not presented as complete (core.io.outputs)."""


class InputWarning(UserWarning):
    """A questionable input that does not stop the job (a near-miss field name, a survey value the
    photos contradict). The CLI prints each on one line of stderr ("warning: ..."); operators
    report them."""
