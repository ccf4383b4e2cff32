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

Bumpless switching: at a switch the incoming controller starts at rest for its current
input with its first output equal to the voltage applied at the previous sample: every
non-integrating mode at its steady value, the integrator mode absorbing the difference
(:func:`bumpless_state`).
Saturation is true saturation; the active controller's back-calculation acts as in the
linear simulator.

Each sample is the one of :mod:`synth.sim.sample` (README "One sample of the closed loop"):
a model with N samples of input dead time runs as its undelayed realisation fed from a
delay line, x' = A x + B u_{k-N} (:class:`synth.sim.sample.PlantSampler`); the force model
starts from rest at contact, its delay line holding its rest input (u - u_c = 0).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .closedloop import DiscreteSS, two_input
from .sample import PlantSampler, controller_step

__all__ = ["FingerTrajectory", "simulate_finger", "bumpless_state"]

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


def bumpless_state(ctrl: DiscreteSS, w: np.ndarray, u_target: float) -> np.ndarray:
    """State of ``ctrl`` at rest for the constant input ``w`` = (r, ym) whose output is ``u_target``.

    In modal coordinates every mode with eigenvalue lambda != 1 takes its steady value for
    the current input, (V^-1 B w)_i / (1 - lambda_i) (so a derivative filter starts with
    no kick); the integrator mode (lambda = 1) takes whatever makes the output equal
    ``u_target``. Without an integrator the least-norm correction of the steady state is used.
    """
    B2, D2 = two_input(ctrl)
    C = np.asarray(ctrl.C, float).reshape(-1)
    if ctrl.n == 0:
        return np.zeros(0)
    ev, V = np.linalg.eig(ctrl.A)
    bw = B2 @ w
    if np.linalg.cond(V) < 1e10:
        z = np.linalg.solve(V, bw.astype(complex))
        integ = np.abs(ev - 1.0) < 1e-9
        x = np.real(V @ np.where(integ, 0.0, z / np.where(integ, 1.0, 1.0 - ev)))
        v = np.real(V[:, int(np.flatnonzero(integ)[0])]) if np.any(integ) else None
    else:  # defective A (repeated modes): least-squares steady state, integrator from the null space of I - A
        M = np.eye(ctrl.n) - ctrl.A
        x = np.linalg.lstsq(M, bw, rcond=None)[0]
        U, sv, Vt = np.linalg.svd(M)
        v = Vt[-1] if sv[-1] < 1e-9 else None
        if v is not None and (ctrl.n == 1 or sv[-2] >= 1e-9):
            # one simple integrator beside repeated other modes (a PID's measurement filter is a double pole):
            # every other mode at its steady value, as in the modal branch. P1 = v w'/(w' v) projects on the
            # integrator (w its left null vector); (M + P1) x = (I - P1) B w has the solution with P1 x = 0
            wl = U[:, -1]
            wv = float(wl @ v)
            if abs(wv) > 1e-9:
                P1 = np.outer(v, wl) / wv
                x = np.linalg.solve(M + P1, bw - P1 @ bw)
    miss = u_target - float(C @ x + D2 @ w)
    if v is not None and abs(float(C @ v)) > 1e-12:
        return x + v * miss / float(C @ v)
    cc = float(C @ C)
    return x + C * miss / cc if cc > 0 else x


def simulate_finger(t, Gp: DiscreteSS, Gf: DiscreteSS, pos_ctrl: DiscreteSS, pos_aw: np.ndarray,
                    force_ctrl: DiscreteSS, force_aw: np.ndarray, object_at: float, r_position: np.ndarray,
                    r_force: np.ndarray, release_k: int, u_limits: tuple[float, float],
                    unload_force: float = 0.0) -> FingerTrajectory:
    """Run one finger through the sequence.

    Parameters
    ----------
    t : ndarray
        Sample times, s.
    Gp, Gf : DiscreteSS
        Strictly proper position (unit/V) and blocked-force (unit/V) models.
    pos_ctrl, force_ctrl : DiscreteSS
        Error-driven or two-input (r, y) controllers with their back-calculation vectors.
    object_at : float
        Tip position of the object's surface (position unit, > 0).
    r_position, r_force : ndarray
        References of the two loops (the force reference is used from contact on).
    release_k : int
        Sample at which unloading starts (the force reference should be zero from here).
    unload_force : float
        Force (force unit) at or below which, after ``release_k``, position control takes over.
    u_limits : (float, float)
        Actuator limits, V.
    """
    if abs(Gp.D) > 0 or abs(Gf.D) > 0:
        raise ValueError("the gripper sequence needs strictly proper finger models")
    N = len(t)
    lo, hi = u_limits
    out = {k: np.zeros(N) for k in ("mode", "contact", "position", "free", "force", "u", "uc")}
    xp = PlantSampler(Gp)
    xf = PlantSampler(Gf)
    ctrls = {POSITION: (pos_ctrl, np.asarray(pos_aw, float)), FORCE: (force_ctrl, np.asarray(force_aw, float))}
    two = {m: two_input(c) for m, (c, _) in ctrls.items()}
    xc = {POSITION: np.zeros(pos_ctrl.n), FORCE: np.zeros(force_ctrl.n)}
    mode, contact, released = POSITION, False, False
    contact_k = lost_k = None
    u_prev, u_c = 0.0, 0.0
    switches = []
    retract_k = None
    for k in range(N):
        p = xp.output()
        if not contact and not released and k < release_k and p >= object_at:
            contact, contact_k, u_c = True, k, u_prev
            xf.reset()
        f_raw = xf.output() if contact else 0.0
        if contact and released and f_raw <= 0.0:
            contact, lost_k = False, k
        force = max(f_raw, 0.0) if contact else 0.0
        pos = object_at if contact else min(p, object_at)
        if not released and k >= release_k and (force <= unload_force or contact_k is None):
            released, retract_k = True, k
        want = FORCE if (contact_k is not None and not released) else POSITION
        ym = force if want == FORCE else pos
        r = r_force[k] if want == FORCE else r_position[k]
        w = np.array([r, ym])
        if want != mode:
            xc[want] = bumpless_state(ctrls[want][0], w, u_prev)
            switches.append((k, mode, want))
            mode = want
        ctrl, aw = ctrls[mode]
        B2, D2 = two[mode]
        u, ucmd, xc[mode] = controller_step(ctrl.A, B2, np.asarray(ctrl.C, float).reshape(-1), D2, aw, xc[mode],
                                            r, ym, lo, hi)
        xp.advance(u)
        if contact:
            xf.advance(u - u_c)
        out["mode"][k], out["contact"][k], out["position"][k], out["free"][k] = mode, contact, pos, p
        out["force"][k], out["u"][k], out["uc"][k] = force, u, ucmd
        u_prev = u
    rf = np.where(out["mode"] == FORCE, r_force, 0.0)
    return FingerTrajectory(np.asarray(t), out["mode"].astype(int), out["contact"].astype(int), np.asarray(r_position),
                            out["position"], out["free"], rf, out["force"], out["u"], out["uc"], contact_k,
                            release_k, retract_k, lost_k, switches)
