"""Exceptions raised by rdw_core.

Tree::

    RdwError
     +-- InvalidSpaceError   a layout that cannot be walked in (also a ValueError)
     +-- InvalidParamsError  controller parameters out of their domain (also a ValueError)
     +-- InvalidInputError   poses or speeds of the wrong shape or range (also a ValueError)
     +-- TableMismatchError  skeleton table bytes that do not fit the space or parameters
"""

from __future__ import annotations


class RdwError(Exception):
    """Root of every error rdw_core raises on purpose."""


class InvalidSpaceError(RdwError, ValueError):
    """A physical space layout is unusable; the message says what is wrong."""


class InvalidParamsError(RdwError, ValueError):
    """A controller parameter is outside its domain; the message names it."""


class InvalidInputError(RdwError, ValueError):
    """Poses, speeds or other array arguments of the wrong shape or range."""


class TableMismatchError(RdwError):
    """Skeleton table bytes that are truncated, of another version, or for another space."""
