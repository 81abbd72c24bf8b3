"""A seeded multi-user simulator for the paper's experiments (Sec. 4).

Every trial of one (configuration, method) pair runs in lockstep as arrays of shape
``(trials, users)``, so a step costs a few dozen numpy calls however many trials there are.
"""

from rdw_core.sim.engine import SimConfig, TrialResult, simulate
from rdw_core.sim.methods import METHODS

__all__ = ["METHODS", "SimConfig", "TrialResult", "simulate"]
