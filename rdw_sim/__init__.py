"""A seeded multi-user simulator and the methods the paper compares against (Sec. 4).

Pure, beside :mod:`rdw_core` rather than inside it: it imports the core, never the other
way round. Every trial of one (configuration, method) pair runs in lockstep as arrays of
shape ``(trials, users)``; a step is a few compiled loops over all of them
(:mod:`rdw_sim.step_kernel`, :mod:`rdw_sim.methods.kernels`), each tested against the numpy
it replaces, which stays beside it as the readable form.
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
