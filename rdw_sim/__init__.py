"""A seeded multi-user simulator and the methods the paper compares against (Sec. 4).

Pure, beside :mod:`rdw_core` rather than inside it: it imports the core, never the other
way round. Every trial of one (configuration, method) pair runs in lockstep as arrays of
shape ``(trials, users)``, so a step costs a few dozen numpy calls however many trials
there are.
"""

from rdw_sim.batch import Batch, SimConfig
from rdw_sim.engine import Simulation, TrialResult, simulate
from rdw_sim.errors import SimError, UnknownMethodError
from rdw_sim.methods import METHODS, make_method

__all__ = [
    "METHODS",
    "Batch",
    "SimConfig",
    "SimError",
    "Simulation",
    "TrialResult",
    "UnknownMethodError",
    "make_method",
    "simulate",
]
