"""Controller families. A new family is one module here and one line in :data:`REGISTRY`."""
from __future__ import annotations

from types import SimpleNamespace

from . import lqr, mpc, pid

__all__ = ["REGISTRY", "get_family"]

REGISTRY = {
    "pid": SimpleNamespace(name="pid", config_model=pid.PIDConfig, synthesize=pid.synthesize,
                           reference_design=pid.reference_design),
    "lqr": SimpleNamespace(name="lqr", config_model=lqr.LQRConfig, synthesize=lqr.synthesize,
                           reference_design=lqr.reference_design),
    "mpc": SimpleNamespace(name="mpc", config_model=mpc.MPCConfig, synthesize=mpc.synthesize,
                           reference_design=lqr.reference_design),
}


def get_family(name: str):
    """The family registered as ``name``."""
    return REGISTRY[name]
