"""Exception hierarchy of shoulder_drake.

Every error raised on purpose by the package derives from
:class:`ShoulderDrakeError`, so callers can catch the whole family at once.
Bad arguments raise :class:`InputError`, which is also a ``ValueError`` so
generic code that expects ``ValueError`` for bad input keeps working.
"""

from __future__ import annotations


class ShoulderDrakeError(Exception):
    """Base class of every error raised by shoulder_drake."""


class InputError(ShoulderDrakeError, ValueError):
    """An argument is unusable; the message names it, its value and what is allowed."""


class ModelError(ShoulderDrakeError):
    """The model (meshes, muscle table, registration) cannot be built."""


class RegistrationError(ModelError):
    """The bones could not be registered well enough to the muscle table.

    Raised by :func:`~shoulder_drake.anatomy.load_anatomy` when the fitted
    scale is implausible or the table points lie too far from their bones
    (limits in :mod:`shoulder_drake.anatomy.registration`); the message
    names the worst points.  ``load_anatomy(..., allow_poor_registration=True)``
    skips the check.
    """


class SolverError(ShoulderDrakeError):
    """A numerical routine failed in a way that cannot be reported as a status."""


__all__ = ["ShoulderDrakeError", "InputError", "ModelError", "RegistrationError", "SolverError"]
