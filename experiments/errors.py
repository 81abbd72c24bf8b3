"""Exceptions raised by the experiments package.

Tree::

    ExperimentError
     +-- LayoutFileError   a layout file that cannot be read or is not a valid room
     +-- SchedulerError    a Dask scheduler that cannot be reached
"""

from __future__ import annotations


class ExperimentError(Exception):
    """Root of every error the experiments raise on purpose."""


class LayoutFileError(ExperimentError, ValueError):
    """The message names the file and the problem."""


class SchedulerError(ExperimentError, ConnectionError):
    """The message names the scheduler's address and what went wrong."""
