"""Exceptions raised by rdw_sim.

Tree::

    SimError
     +-- UnknownMethodError   a method name the simulator does not offer (also a ValueError)
     +-- InvalidSetupError    a run that cannot start: speeds, seeds or a room without room
"""

from __future__ import annotations


class SimError(Exception):
    """Root of every error rdw_sim raises on purpose."""


class UnknownMethodError(SimError, ValueError):
    """The named redirection method does not exist; the message lists those that do."""


class InvalidSetupError(SimError, ValueError):
    """The simulation cannot start as asked; the message says why."""
