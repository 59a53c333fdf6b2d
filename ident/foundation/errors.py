"""The project's exception hierarchy.

Every error the project raises on purpose derives from :class:`PiezoError`, so a caller (and
the ``piezo`` command line) can tell "the input was wrong, and the message says how" from a
defect in the program. The subclasses keep the builtin base a Python user expects:

* :class:`InputError` (also a :class:`ValueError`): an argument, a file or a setting is not
  what the function accepts. The message names the argument or file, what was expected and
  what was found. Each module's specific errors (``DescriptionError``, ``RecordingError``,
  ``ShapeError`` ...) subclass it.
* :class:`NumericalError` (also an :class:`ArithmeticError`): the input passed every check but
  the computation cannot go on (a singular system, no convergence); the message says what about
  the input caused it and what to change. Public functions translate ``numpy.linalg.LinAlgError``
  into this where the cause is the input.

Exceptions that do not derive from :class:`PiezoError` (``TypeError`` for API misuse,
``LinAlgError`` escaping a solver) are defects or misuse, and the command line reports them as
internal errors.
"""

from __future__ import annotations

__all__ = ["InputError", "NumericalError", "PiezoError"]


class PiezoError(Exception):
    """Base class of every error the project raises on purpose."""


class InputError(PiezoError, ValueError):
    """An argument, file or setting is not what the function accepts."""


class NumericalError(PiezoError, ArithmeticError):
    """A computation on valid-looking input cannot proceed; the message says what to change."""
