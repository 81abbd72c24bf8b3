"""Exceptions raised by the experiments package.

Tree::

    ExperimentError
     +-- LayoutFileError   a layout file that cannot be read or is not a valid room
"""

from __future__ import annotations


class ExperimentError(Exception):
    """Root of every error the experiments raise on purpose."""


class LayoutFileError(ExperimentError, ValueError):
    """The message names the file and the problem."""
