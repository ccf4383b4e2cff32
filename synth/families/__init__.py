"""Controller families. A new family is one module here and one line in :data:`REGISTRY`."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from ..problem import DesignProblem
from ..sim.closedloop import DiscreteSS
from ..sim.sample import LinearRunner
from . import lqr, mpc, pid
from .base import Design

__all__ = ["REGISTRY", "get_family", "controller_entry", "design_from_entry", "loop_controller"]

REGISTRY = {
    "pid": SimpleNamespace(name="pid", config_model=pid.PIDConfig, synthesize=pid.synthesize,
                           reference_design=pid.reference_design,
                           space=lambda pr: _box(pid.pid_space(pr, pr.controller))),
    "lqr": SimpleNamespace(name="lqr", config_model=lqr.LQRConfig, synthesize=lqr.synthesize,
                           reference_design=lqr.reference_design, space=lambda pr: lqr.lqr_space(pr, pr.controller)),
    "mpc": SimpleNamespace(name="mpc", config_model=mpc.MPCConfig, synthesize=mpc.synthesize,
                           reference_design=lqr.reference_design, rebuild=mpc.rebuild,
                           space=lambda pr: mpc.mpc_space(pr, pr.controller)),
}


def _box(pid_space) -> tuple:
    """(names, lower, upper, kinds) of what :func:`synth.families.pid.pid_space` returns."""
    names, lo, hi, _, _, _, kinds = pid_space
    return names, lo, hi, kinds


def get_family(name: str):
    """The family registered as ``name``."""
    return REGISTRY[name]


def controller_entry(problem: DesignProblem, design: Design) -> dict:
    """The certificate's ``controller`` entry: C(z) of the feedback path, the parameters, the realisation."""
    ss = design.controller
    d = {"type": design.family, "Ts": problem.Ts, "num": [float(v) for v in design.num],
         "den": [float(v) for v in design.den],
         "num_den": "C(z) of the feedback path: u = -C(z) y_m (error-driven controllers: u = C(z) (r - y_m))"}
    d.update(design.parameters)
    d["state_space"] = {"A": np.asarray(ss.A).tolist(), "B": np.asarray(ss.B).tolist(), "C": np.asarray(ss.C).tolist(),
                        "D": np.asarray(ss.D).tolist(), "anti_windup": [float(v) for v in design.anti_windup],
                        "inputs": "r - y_m (error-driven)" if np.ndim(ss.B) == 1 else "[r, y_m] (two-input)",
                        "note": "back-calculation adds anti_windup * (u - u_cmd) to the state update"}
    return d


def design_from_entry(entry: dict, problem: DesignProblem | None = None, method: str = "") -> Design:
    """Rebuild the design a certificate's controller entry describes.

    A linear controller comes back from its state-space realisation and C(z); a family whose
    law is not linear (MPC: a QP every sample) rebuilds it from the certified parameters,
    which needs the ``problem``.
    """
    fam = REGISTRY.get(entry["type"])
    rebuild = getattr(fam, "rebuild", None) if fam is not None else None
    if rebuild is not None:
        if problem is None:
            raise ValueError(f"a {entry['type']} certificate is rebuilt against its problem")
        return rebuild(problem, entry)
    s = entry["state_space"]
    m = len(s["B"])
    D = s["D"]
    ss = DiscreteSS(np.asarray(s["A"], float).reshape(m, m), np.asarray(s["B"], float),
                    np.asarray(s["C"], float), float(D) if np.ndim(D) == 0 else np.asarray(D, float))
    return Design(entry["type"], {k: v for k, v in entry.items() if k not in ("state_space",)}, ss,
                  np.asarray(s["anti_windup"], float), np.asarray(entry["num"], float), np.asarray(entry["den"], float),
                  {}, method)


def loop_controller(design: Design, u_limits: tuple[float, float]):
    """The design's law run sample by sample, for a loop that switches controllers (the gripper sequence).

    A linear law (PID, LQR) is its realisation with back-calculation at ``u_limits`` (V)
    (:class:`synth.sim.sample.LinearRunner`); a law that is not linear (MPC) is its own runner, the QP
    at its spec's limits. Either has ``reset``, ``step(r, y_m) -> u_cmd`` and ``start_at(r, y_m, u)``
    (:mod:`synth.sim.sample`, "Loop controllers").
    """
    if design.runner is not None:
        return design.runner
    return LinearRunner(design.controller, design.anti_windup, u_limits)
