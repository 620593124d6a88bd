"""Typed errors of usdhair.

Every error a user can cause derives from :class:`InputError` (CLI exit code 2); failures of
the processing itself derive from :class:`ProcessingError` (exit code 1). Messages say what to
fix, naming the prim, file or parameter concerned.
"""

from __future__ import annotations


class UsdhairError(Exception):
    """Base class of every error usdhair raises on purpose."""

    exit_code = 1


class InputError(UsdhairError):
    """The input stage, a flag or a parameter is wrong; the message says what to change."""

    exit_code = 2


class StageError(InputError):
    """The USD stage cannot be opened or does not hold what usdhair needs."""


class MeshError(InputError):
    """A mesh's topology or points are unusable (holes, bad indices, NaN points, ...)."""


class ParamError(InputError):
    """An unknown parameter key, a value of the wrong type or out of its range."""


class OutputError(InputError):
    """The output path cannot be written (missing directory, not writable, equal to input)."""


class DependencyError(UsdhairError):
    """A required third-party module (OpenVDB, USD) is missing; the message says how to install it."""

    exit_code = 2


class ProcessingError(UsdhairError):
    """A pipeline stage could not produce a usable result (e.g. zero guides)."""

    exit_code = 1
