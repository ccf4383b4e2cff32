"""One finger through approach, contact, force control and release: a two-mode plant with switched controllers.

The finger model (all signals at Ts; position in the position model's unit, force in the
force model's unit):

* Free deflection ``p`` follows the identified position model Gp driven by the applied
  voltage u, always (the strip bends whether or not the tip is blocked).
* Contact begins at the first sample of the approach at which ``p >= object_at``. From then
  the tip is blocked at ``object_at`` and the tip force is ``F = max(0, Gf (u - u_c))``:
  the identified blocked-force model Gf, from rest at contact, driven by the voltage above
  the contact voltage ``u_c`` (the load-cell identification subtracted the initial contact
  force the same way, Section 4.3).
* Contact ends, once released, at the first sample at which ``Gf (u - u_c) <= 0`` (the
  finger no longer presses); the tip then follows ``min(p, object_at)``.
* The position controller runs from t = 0; the force controller replaces it at contact.
  At ``release_at`` the force reference goes to zero (unloading); once the measured force
  is at or below ``unload_force`` the position controller takes over again and retracts.

Controllers of any family run sample by sample through one protocol (:mod:`synth.sim.sample`,
"Loop controllers"): a linear law (PID, LQR) as :class:`synth.sim.sample.LinearRunner`, an MPC
as its QP law (:class:`synth.families.mpc.MPCController`). The loop applies sat(u_cmd).

Bumpless switching: at a switch the incoming controller takes over with its first output
equal to the voltage applied at the previous sample (``start_at``, the state of
:func:`bumpless_state`, the same computation as the exported C code's ``init_bumpless``): every
non-integrating mode at its steady value for the current input, the integrating mode absorbing
the difference -- a PID's integrator; an LQR's integrator, its observer and stored reference at
their steady values; an MPC's disturbance estimate, the plant-state estimate at its steady
value, the previous-voltage state and the plan at u, the QP's iterates reset (warm start from
the plan). A linear law, unsaturated, so starts with no jump (to rounding); an MPC whose plan
meets a limit solves its QP, and the jump that leaves is what the sequence reports and bounds.
Saturation is true saturation; the active controller's back-calculation acts as in the
linear simulator.

Each sample is the one of :mod:`synth.sim.sample` (README "One sample of the closed loop"):
a model with N samples of input dead time runs as its undelayed realisation fed from a
delay line, x' = A x + B u_{k-N} (:class:`synth.sim.sample.PlantSampler`); the force model
starts from rest at contact, its delay line holding its rest input (u - u_c = 0). A
computation delay of the controllers (a spec's ``computation_delay``, in its models as
z^-N) is one more delay line between the controllers and the strip, shared by the two loops
(the rig has one): the strip receives u_{k-N} in either mode, and u_c is the voltage at the
strip at contact.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .closedloop import DiscreteSS
from .sample import DelayLine, LinearRunner, PlantSampler, bumpless_state

__all__ = ["FingerTrajectory", "simulate_finger", "run_finger", "bumpless_state"]

POSITION, FORCE = 0, 1


@dataclass
class FingerTrajectory:
    """Sampled signals of one finger (see the module docstring for the model)."""

    t: np.ndarray
    mode: np.ndarray          # 0 position control, 1 force control
    contact: np.ndarray       # 1 while the tip touches the object
    r_position: np.ndarray
    position: np.ndarray      # tip position (blocked at object_at while in contact)
    free_deflection: np.ndarray
    r_force: np.ndarray
    force: np.ndarray
    u: np.ndarray
    u_cmd: np.ndarray
    contact_k: int | None
    release_k: int | None
    retract_k: int | None     # sample at which position control took over again (unloaded)
    lost_k: int | None        # first sample without contact after the release
    switches: list            # (k, from_mode, to_mode)


def simulate_finger(t, Gp: DiscreteSS, Gf: DiscreteSS, pos_ctrl: DiscreteSS, pos_aw: np.ndarray,
                    force_ctrl: DiscreteSS, force_aw: np.ndarray, object_at: float, r_position: np.ndarray,
                    r_force: np.ndarray, release_k: int, u_limits: tuple[float, float],
                    unload_force: float = 0.0, computation_delay: int = 0) -> FingerTrajectory:
    """Run one finger through the sequence with two linear controllers (:func:`run_finger` with :class:`LinearRunner`).

    ``pos_ctrl``, ``force_ctrl``: error-driven or two-input (r, y) controllers; ``pos_aw``, ``force_aw``
    their back-calculation vectors. The other parameters are :func:`run_finger`'s.
    """
    return run_finger(t, Gp, Gf, LinearRunner(pos_ctrl, pos_aw, u_limits), LinearRunner(force_ctrl, force_aw, u_limits),
                      object_at, r_position, r_force, release_k, u_limits, unload_force, computation_delay)


def run_finger(t, Gp: DiscreteSS, Gf: DiscreteSS, position, force, object_at: float, r_position: np.ndarray,
               r_force: np.ndarray, release_k: int, u_limits: tuple[float, float], unload_force: float = 0.0,
               computation_delay: int = 0) -> FingerTrajectory:
    """Run one finger through the sequence.

    Parameters
    ----------
    t : ndarray
        Sample times, s.
    Gp, Gf : DiscreteSS
        Strictly proper position (unit/V) and blocked-force (unit/V) models of the strip, without the
        controllers' computation delay (a plant file's own input delay stays in them).
    position, force : object
        The two loops' controllers, run sample by sample (:mod:`synth.sim.sample`, "Loop controllers"):
        ``reset()``, ``step(r, y_m) -> u_cmd`` (V), ``start_at(r, y_m, u)``; built for ``u_limits``.
    object_at : float
        Tip position of the object's surface (position unit, > 0).
    r_position, r_force : ndarray
        References of the two loops (the force reference is used from contact on).
    release_k : int
        Sample at which unloading starts (the force reference should be zero from here).
    u_limits : (float, float)
        Actuator limits, V.
    unload_force : float
        Force (force unit) at or below which, after ``release_k``, position control takes over.
    computation_delay : int
        Samples from measuring y_k to applying u_k (the specs' ``computation_delay``): one delay line
        (:class:`synth.sim.sample.DelayLine`) between the controllers and the strip, shared by both loops,
        so the strip receives v_k = u_{k-N}; the contact voltage u_c is the voltage at the strip when
        contact begins.

    Returns
    -------
    FingerTrajectory
        ``u`` is the controllers' applied (saturated) voltage u_k, the one whose jumps the switches report.
    """
    if abs(Gp.D) > 0 or abs(Gf.D) > 0:
        raise ValueError("the gripper sequence needs strictly proper finger models")
    N = len(t)
    lo, hi = u_limits
    out = {k: np.zeros(N) for k in ("mode", "contact", "position", "free", "force", "u", "uc")}
    xp = PlantSampler(Gp)
    xf = PlantSampler(Gf)
    line = DelayLine(computation_delay)  # the controllers' computation delay: one line ahead of the strip
    ctrls = {POSITION: position, FORCE: force}
    for c in ctrls.values():
        c.reset()
    mode, contact, released = POSITION, False, False
    contact_k = lost_k = None
    u_prev, u_c, v_prev = 0.0, 0.0, 0.0
    switches = []
    retract_k = None
    for k in range(N):
        p = xp.output()
        if not contact and not released and k < release_k and p >= object_at:
            contact, contact_k, u_c = True, k, v_prev
            xf.reset()
        f_raw = xf.output() if contact else 0.0
        if contact and released and f_raw <= 0.0:
            contact, lost_k = False, k
        force_k = max(f_raw, 0.0) if contact else 0.0
        pos = object_at if contact else min(p, object_at)
        if not released and k >= release_k and (force_k <= unload_force or contact_k is None):
            released, retract_k = True, k
        want = FORCE if (contact_k is not None and not released) else POSITION
        ym = force_k if want == FORCE else pos
        r = r_force[k] if want == FORCE else r_position[k]
        if want != mode:
            ctrls[want].start_at(r, ym, u_prev)
            switches.append((k, mode, want))
            mode = want
        ucmd = ctrls[mode].step(r, ym)
        u = min(max(ucmd, lo), hi)
        v = line.push(u)
        xp.advance(v)
        if contact:
            xf.advance(v - u_c)
        out["mode"][k], out["contact"][k], out["position"][k], out["free"][k] = mode, contact, pos, p
        out["force"][k], out["u"][k], out["uc"][k] = force_k, u, ucmd
        u_prev, v_prev = u, v
    rf = np.where(out["mode"] == FORCE, r_force, 0.0)
    return FingerTrajectory(np.asarray(t), out["mode"].astype(int), out["contact"].astype(int), np.asarray(r_position),
                            out["position"], out["free"], rf, out["force"], out["u"], out["uc"], contact_k,
                            release_k, retract_k, lost_k, switches)
