"""The redirection methods the simulator compares, by name."""

from __future__ import annotations

from rdw_sim.errors import UnknownMethodError
from rdw_sim.methods.apf import DAPF, MessingerAPF, ThomasAPF
from rdw_sim.methods.base import Method, PlanningMethod, SteeringMethod
from rdw_sim.methods.bottleneck import Bottleneck
from rdw_sim.methods.fairwalk import FairWalk
from rdw_sim.methods.srl import SRL
from rdw_sim.methods.steer_to import S2C, S2O, ZigZag

_CLASSES: dict[str, type[Method]] = {
    "none": SteeringMethod,
    "s2c": S2C,
    "s2o": S2O,
    "zigzag": ZigZag,
    "thomas-apf": ThomasAPF,
    "messinger-apf": MessingerAPF,
    "dapf": DAPF,
    "srl": SRL,
    "bottleneck": Bottleneck,
    "fairwalk": FairWalk,
}
METHODS = tuple(_CLASSES)


def make_method(name: str) -> Method:
    """A fresh method object; :class:`UnknownMethodError` lists the names there are."""
    if name not in _CLASSES:
        raise UnknownMethodError(f"unknown method {name!r}; choose from {', '.join(METHODS)}")
    return _CLASSES[name]()


__all__ = ["METHODS", "Method", "PlanningMethod", "SteeringMethod", "make_method"]
