"""Exceptions raised by rdw_core.

Tree::

    RdwError
     +-- InvalidSpaceError   a layout that cannot be walked in (also a ValueError)
     +-- InvalidParamsError  controller parameters out of their domain (also a ValueError)
"""

from __future__ import annotations


class RdwError(Exception):
    """Root of every error rdw_core raises on purpose."""


class InvalidSpaceError(RdwError, ValueError):
    """A physical space layout is unusable; the message says what is wrong."""


class InvalidParamsError(RdwError, ValueError):
    """A controller parameter is outside its domain; the message names it."""
