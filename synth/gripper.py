"""The gripper sequence stage: committed finger controllers run together through pick, hold and release.

``run_sequence`` reads a sequence file (:mod:`synth.spec.sequence`), rebuilds every
finger's position and force controllers from their lock certificates (any family: PID, LQR,
MPC; :func:`synth.certificate.design_from_certificate`), simulates each finger with the
two-mode model of :mod:`synth.sim.hybrid` (each law sample by sample, an MPC's QP included;
bumpless switches; the specs' computation delay on one delay line), checks every phase's
requirements by their definitions (STEPSPECS on the force and position steps, contact
timing, hold error, voltage, the voltage jump at each switch) and writes
``<out>/<stem>/sequence.json``, one CSV per finger and one plot of every finger.

A finger's controller is refused with a located error (file, line; nothing written) when its
spec has no committed certificate, the certificate is stale or fails its spec, its plant
measures the other loop's quantity (a position controller named as ``force_spec``), the
finger's plant of that loop (``plants``) is not one the spec was designed for, an MPC's QP
bounds the voltage to other limits than the sequence's actuator, or the finger's two specs
declare different computation delays.

A ``kind: position-sequence`` file is the position-only pick-hold-drop of Fig. 6-14 (fingers
without a force model, e.g. the spoon-tipped ones of Section 6.3): each finger's committed
position controller runs alone on its nominal plant, the reference zero, then at ``grasp_at``
the position the finger's model holds at a steady ``grasp_hold_voltage``, then at
``release_at`` the position it holds at ``release_hold_voltage`` (zero by default); the
initial regulation, the grasp step, the hold and the release step are checked per finger.
"""
from __future__ import annotations

import hashlib
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .version import __version__
from .analysis.stepinfo import step_metrics
from .errors import InputError, SpecError
from .report.files import csv_text, staged_directory, write_json_atomic, write_text_atomic
from .report.plots import position_sequence_plot, sequence_plot
from .sim.closedloop import simulate
from .families import loop_controller
from .sim.closedloop import tf_to_ss
from .sim.hybrid import run_finger
from .sim.runner import simulate_runner
from .spec.load import load_problem
from .spec.sequence import PositionSequenceSpec, SequenceSpec
from .strict import validate_document
from .yamlio import position_of, read_yaml
from .units import UnitError, parse_quantity
from .verify.verifier import requirement_check

__all__ = ["SequenceResult", "PositionSequenceSpec", "load_sequence", "run_sequence"]


@dataclass
class SequenceResult:
    path: str
    passed: bool
    certificate: dict
    messages: list
    out_dir: Path | None = None


@dataclass
class _Loop:
    """One loop of a finger: the committed controller it runs and the model of the strip it acts on."""

    problem: object      # DesignProblem of the spec
    design: object       # the certificate's design (any family)
    cert: str            # the lock's path
    plant: object        # Plant: the finger's model of this loop (the spec's, computation delay included)
    model_tf: tuple      # (num, den) of that model without the computation delay (the loop's delay line carries it)
    model: object        # its DiscreteSS
    runner: object = None  # the law run sample by sample (synth.families.loop_controller), built per run

    @property
    def family(self) -> str:
        return self.design.family


@dataclass
class _Finger:
    name: str
    entry: object
    pos: _Loop
    frc: _Loop
    computation_delay: int  # samples, the same for both loops (one rig)
    object_at: float       # position unit
    approach_to: float     # position unit
    release_to: float      # position unit
    touch_force: float     # force unit
    grasp_force: float
    unload_force: float
    hold_error_max: float | None

    @property
    def position(self):
        return self.pos.problem

    @property
    def force(self):
        return self.frc.problem


def _qty(value, unit, data, key, spath) -> float:
    try:
        return parse_quantity(value, unit)
    except UnitError as exc:
        raise SpecError(f"{'.'.join(map(str, key))}: {exc}", position_of(data, key, spath)) from None


def _design_for(spec_path: str, controllers: Path, data, key, spath):
    """(problem, design, lock path) of the committed certificate of ``spec_path``: current and passing.

    Located errors (``key`` in the sequence file): no spec, no lock, a lock stale for the spec or its
    plants (:func:`synth.lock.stale_reasons`), a lock whose verdict is ``fail``, a plant with feedthrough.
    """
    from .certificate import design_from_certificate, read_certificate
    from .lock import stale_reasons
    loc = position_of(data, key, spath)
    p = Path(spec_path)
    if not p.is_absolute():
        p = (Path(spath).parent / p) if not p.exists() else p
    try:
        problem = load_problem(p)
    except FileNotFoundError:
        raise SpecError(f"spec {spec_path!r} not found", loc) from None
    lock = controllers / f"{p.stem}.json"
    if not lock.is_file():
        raise SpecError(f"no committed controller {lock} for {spec_path}: compile it first", loc)
    try:
        cert = read_certificate(lock)
    except InputError as exc:
        raise SpecError(f"{spec_path}: {exc}", loc) from None
    stale = stale_reasons(problem, cert)
    if stale:
        raise SpecError(f"{lock} is not the current certificate of {spec_path}: {stale[0]}", loc)
    if cert.get("verdict") == "fail":
        raise SpecError(f"the committed controller {lock} fails its spec {spec_path} (verdict fail): a sequence runs "
                        "only controllers that meet their specs", loc)
    if problem.plant.has_feedthrough:
        raise SpecError(f"{spec_path}: plant {problem.plant.name} has direct feedthrough; the finger model needs "
                        "strictly proper plants", loc)
    design = design_from_certificate(cert, problem)
    return problem, design, str(lock)


def _loop_for(spec_path: str, loop: str, finger: str, plant_name: str, controllers: Path, data, key, spath,
              u_limits: tuple) -> _Loop:
    """The ``loop`` ("position" or "force") of ``finger``: its spec's committed controller on the finger's plant.

    Beyond :func:`_design_for`: the spec's plant must measure the loop's quantity (a position
    controller cannot run a force phase), the finger's plant of that loop must be one the spec was
    designed for (its nominal plant or one it names), and an MPC's QP must bound the voltage at the
    sequence's actuator limits (its law clips to its own).
    """
    loc = position_of(data, key, spath)
    problem, design, lock = _design_for(spec_path, controllers, data, key, spath)
    quantity = problem.plant.quantity
    if quantity != loop:
        raise SpecError(f"{finger}: {spec_path} is a {quantity} controller (plant {problem.plant.name}); the {loop} "
                        f"phases need a {loop} controller: name a {loop} spec as {loop}_spec", loc)
    plants = {pl.name: pl for pl in (problem.plants or (problem.plant,))}
    if plant_name not in plants:
        raise SpecError(f"{finger}: {spec_path} controls {', '.join(plants)}, not {finger}'s {loop} plant "
                        f"{plant_name} (plants.{loop}): name a spec designed for it", loc)
    if design.runner is not None and (problem.u_min, problem.u_max) != tuple(u_limits):
        raise SpecError(f"{finger}: the {design.family} of {spec_path} bounds the voltage to [{problem.u_min:g}, "
                        f"{problem.u_max:g}] V in its QP, the sequence's actuator is [{u_limits[0]:g}, "
                        f"{u_limits[1]:g}] V: they must be the same", loc)
    plant = plants[plant_name]
    num, den = _without_computation_delay(plant, problem.computation_delay_samples)
    return _Loop(problem, design, lock, plant, (num, den), tf_to_ss(num, den))


def _without_computation_delay(plant, samples: int):
    """num, den of ``plant`` without the spec's computation delay (its last ``samples`` zeros of den).

    :func:`synth.plant.library.with_input_delay` appended them; the plant file's own input delay
    stays (a delay line of that model). The finger's loop carries the computation delay itself, in
    one line shared by both models (:func:`synth.sim.hybrid.run_finger`).
    """
    num, den = plant.num, plant.den
    if samples:
        if den.size <= samples or np.any(den[-samples:] != 0):
            raise ValueError(f"plant {plant.name}: its denominator does not end in the {samples} zeros of the "
                             "computation delay")
        den = den[:-samples]
    return num, den


def load_sequence(path: str | Path, controllers: str | Path = "controllers"):
    """Parse and validate a sequence file and resolve its fingers; raises SpecError with file and line."""
    spath = str(path)
    data = read_yaml(path, SpecError)
    if isinstance(data, dict) and "kind" not in data and "controller" in data:
        raise SpecError(f"{path} is a spec, not a gripper sequence (kind: gripper-sequence): run 'synth compile {path}'",
                        position_of(data, ("controller",), spath))
    if isinstance(data, dict) and data.get("kind") == "position-sequence":
        return _load_position_sequence(spath, data, Path(controllers))
    seq = validate_document(SequenceSpec, data, spath, SpecError, what="sequence")
    fingers = []
    Ts = None
    lim = (seq.actuator.min, seq.actuator.max)
    for i, f in enumerate(seq.fingers):
        pos = _loop_for(f.position_spec, "position", f.name, f.plants.position, Path(controllers), data,
                        ("fingers", i, "position_spec"), spath, lim)
        frc = _loop_for(f.force_spec, "force", f.name, f.plants.force, Path(controllers), data,
                        ("fingers", i, "force_spec"), spath, lim)
        for lp, key in ((pos, "position_spec"), (frc, "force_spec")):
            if Ts is None:
                Ts = lp.problem.Ts
            if not math.isclose(lp.problem.Ts, Ts):
                raise SpecError(f"{f.name}: {lp.plant.name} has Ts {lp.problem.Ts:g} s, the others {Ts:g} s",
                                position_of(data, ("fingers", i, key), spath))
        nd = (pos.problem.computation_delay_samples, frc.problem.computation_delay_samples)
        if nd[0] != nd[1]:  # one rig computes both loops: one delay from measuring to applying
            raise SpecError(f"{f.name}: {f.force_spec} declares a computation delay of {nd[1]} samples, "
                            f"{f.position_spec} {nd[0]}: the finger's two loops run on one rig, with one delay",
                            position_of(data, ("fingers", i, "force_spec"), spath))
        punit, funit = pos.plant.output_unit, frc.plant.output_unit
        obj = _qty(f.object_at, punit, data, ("fingers", i, "object_at"), spath)
        if obj <= 0:
            raise SpecError("object_at must be positive (fingers close in the + direction)",
                            position_of(data, ("fingers", i, "object_at"), spath))
        ph, rq = seq.phases, seq.requirements
        app = _qty(ph.approach_to, punit, data, ("phases", "approach_to"), spath)
        if app <= obj:
            raise SpecError(f"approach_to ({app:g} {punit}) must lie beyond {f.name}'s object_at "
                            f"({obj:g} {punit}) so the tip reaches the object",
                            position_of(data, ("phases", "approach_to"), spath))
        hold = None if rq.hold_error_max is None else \
            _qty(rq.hold_error_max, funit, data, ("requirements", "hold_error_max"), spath)
        fingers.append(_Finger(
            f.name, f, pos, frc, nd[0], obj, app,
            _qty(ph.release_to, punit, data, ("phases", "release_to"), spath),
            _qty(ph.touch_force, funit, data, ("phases", "touch_force"), spath),
            _qty(ph.grasp_force, funit, data, ("phases", "grasp_force"), spath),
            _qty(ph.unload_force, funit, data, ("phases", "unload_force"), spath), hold))
    return seq, data, fingers


def _step(t, y, k0, k1, start, value, rq, label, unit, checks, metrics):
    """STEPSPECS on y[k0:k1] for a step start -> value at k0 (sample before the step included)."""
    ka = max(k0 - 1, 0)
    tt = t[ka:k1] - t[k0]
    sm = step_metrics(tt, y[ka:k1] - start, yss=value - start, band_pct=rq.settling_band, target=value - start)
    metrics[label] = {"at_s": float(t[k0]), "from": start, "to": value, "overshoot_pct": sm.overshoot_pct,
                      "rise_time_s": sm.rise_time_s, "settling_time_s": sm.settling_time_s,
                      "final_value": sm.final_value + start}
    d = f"{label}: {start:g} -> {value:g} {unit} at {t[k0]:g} s"
    if rq.overshoot_max is not None:
        checks.append(requirement_check(f"{label}.overshoot", sm.overshoot_pct, rq.overshoot_max, "%", detail=d))
    if rq.rise_time_max is not None:
        checks.append(requirement_check(f"{label}.rise_time", sm.rise_time_s, rq.rise_time_max, "s", detail=d))
    if rq.settling_time_max is not None:
        checks.append(requirement_check(f"{label}.settling_time", sm.settling_time_s, rq.settling_time_max, "s",
                                        detail=f"{d}; {rq.settling_band:g} % band"))
    return sm


def _verify_finger(seq, fg: _Finger, tr):
    ph, rq = seq.phases, seq.requirements
    t = tr.t
    punit, funit = fg.pos.plant.output_unit, fg.frc.plant.output_unit
    touch, grasp, rel_to = fg.touch_force, fg.grasp_force, fg.release_to
    k_app = int(np.searchsorted(t, ph.approach_at - 1e-9))
    k_grasp = int(np.searchsorted(t, ph.grasp_at - 1e-9))
    k_rel = tr.release_k
    checks, metrics = [], {}
    tc = (t[tr.contact_k] - t[k_app]) if tr.contact_k is not None else math.inf
    metrics["contact_time_s"] = float(t[tr.contact_k]) if tr.contact_k is not None else None
    checks.append(requirement_check("approach.contact_time", tc, rq.contact_within, "s",
                                    detail="time from approach_at to the first sample at which the tip touches"))
    if tr.contact_k is not None and tr.contact_k < k_grasp:
        _step(t, tr.force, tr.contact_k, k_grasp, 0.0, touch, rq.touch, "touch", funit, checks, metrics)
    else:
        checks.append(requirement_check("touch.contact_before_grasp", tc + ph.approach_at, ph.grasp_at, "s",
                                        detail="contact must happen before grasp_at"))
    sm = _step(t, tr.force, k_grasp, k_rel, touch, grasp, rq.grasp, "grasp", funit, checks, metrics)
    if tr.contact_k is not None:
        held = bool(np.all(tr.contact[tr.contact_k:k_rel] == 1))
        checks.append(requirement_check("hold.contact_kept", 0.0 if held else 1.0, 0.0, "lost",
                                        detail="the tip stays in contact from contact to release_at"))
    if fg.hold_error_max is not None:
        lim = fg.hold_error_max
        ts = sm.settling_time_s if math.isfinite(sm.settling_time_s) else (t[k_rel] - t[k_grasp])
        k_h = min(k_grasp + int(math.ceil(ts / (t[1] - t[0]))), k_rel - 1)
        err = float(np.max(np.abs(tr.force[k_h:k_rel] - grasp))) if k_h < k_rel else math.inf
        metrics["hold_from_s"] = float(t[k_h])
        checks.append(requirement_check("hold.force_error", err, lim, funit,
                                        detail="max |F - grasp_force| from the grasp step's settling to release_at"))
    k_ret = tr.retract_k
    metrics["retract_s"] = float(t[k_ret]) if k_ret is not None else None
    if rq.unload_within is not None:
        tu = (t[k_ret] - t[k_rel]) if k_ret is not None else math.inf
        checks.append(requirement_check("release.unload_time", tu, rq.unload_within, "s",
                                        detail="time from release_at until the force is at or below unload_force"))
    if k_ret is not None:
        _step(t, tr.position, k_ret, len(t), fg.object_at, rel_to, rq.release, "release", punit, checks, metrics)
    metrics["contact_lost_s"] = float(t[tr.lost_k]) if tr.lost_k is not None else None
    checks.append(requirement_check("release.contact_lost", 0.0 if tr.lost_k is not None else 1.0, 0.0, "kept",
                                    detail="the finger lets go of the object after release_at"))
    metrics["u_at_contact_V"] = float(tr.u[tr.contact_k - 1]) if tr.contact_k else None
    jumps = []
    for k, a, b in tr.switches:
        j = abs(tr.u[k] - tr.u[k - 1]) if k > 0 else abs(tr.u[k])
        fam = {0: fg.pos.family, 1: fg.frc.family}
        jumps.append({"k": k, "t_s": float(t[k]), "from": "force" if a else "position", "to": "force" if b else "position",
                      "from_family": fam[a], "to_family": fam[b], "voltage_jump_V": float(j)})
        checks.append(requirement_check("switch.voltage_jump", float(j), rq.switch_jump_max, "V",
                                        detail=f"|u(k) - u(k-1)| at the switch from {fam[a]} {'force' if a else 'position'} "
                                               f"to {fam[b]} {'force' if b else 'position'} control at {t[k]:g} s"))
    metrics["switches"] = jumps
    metrics["switch_jump_max_V"] = max((j["voltage_jump_V"] for j in jumps), default=0.0)
    # the applied voltage is information (true saturation keeps it inside the limits), not a requirement
    lo, hi = seq.actuator.min, seq.actuator.max
    metrics["u_max_V"], metrics["u_min_V"] = float(np.max(tr.u)), float(np.min(tr.u))
    metrics["saturated_time_s"] = float(np.sum((tr.u <= lo) | (tr.u >= hi))) * float(t[1] - t[0])
    return checks, metrics


def _g(x) -> str:
    """A log line's number: 4 significant digits, or as it is (None: no contact)."""
    return f"{x:.4g}" if isinstance(x, (int, float)) else str(x)


def _finger_verdict(name: str, checks: list, messages: list) -> bool:
    """Whether every check of a finger passed; each failed one appended to ``messages`` with value and limit."""
    for c in checks:
        if not c.passed:
            messages.append(f"{name}: {c.name} = {c.value:.4g} {c.unit}, limit {c.limit:g}")
    return all(c.passed for c in checks)


def _model_row(lp: _Loop) -> dict:
    """The strip's model of one loop as the report publishes it: num/den without the computation delay."""
    return {"num": np.asarray(lp.model_tf[0]).tolist(), "den": np.asarray(lp.model_tf[1]).tolist()}


def _qp_stats(runner) -> dict:
    """An MPC loop's QP record over the sequence: solves, the most iterations one took, fallbacks (deterministic)."""
    st = runner.stats
    return {"qp_solves": int(st.osqp_calls), "qp_iterations_max": int(st.osqp_iters_max),
            "qp_fallbacks": int(st.failures)}


def run_sequence(path: str | Path, out_dir: str | Path = "build", controllers: str | Path = "controllers",
                 log=lambda s: None) -> SequenceResult:
    """Simulate and verify a gripper sequence; write its certificate, CSVs and plots.

    Returns
    -------
    SequenceResult
    """
    t0 = time.perf_counter()
    path = Path(path)
    spath = str(path)
    seq, _, fingers = load_sequence(path, controllers)
    if isinstance(seq, PositionSequenceSpec):
        return _run_position_sequence(path, seq, fingers, out_dir, t0, log)
    ph = seq.phases
    Ts = fingers[0].position.Ts
    N = int(math.floor(ph.duration / Ts + 1e-9)) + 1
    t = np.arange(N) * Ts
    k_rel = int(np.searchsorted(t, ph.release_at - 1e-9))
    rows, trajs, messages = [], [], []
    lim = (seq.actuator.min, seq.actuator.max)
    for fg in fingers:
        punit, funit = fg.pos.plant.output_unit, fg.frc.plant.output_unit
        r_pos = np.where(t >= ph.approach_at - 1e-12, fg.approach_to, 0.0)
        if ph.approach_ramp > 0:  # a gentler approach: the tip meets the object nearer the voltage that holds it
            r_pos = fg.approach_to * np.clip((t - ph.approach_at) / ph.approach_ramp, 0.0, 1.0)
        r_pos = np.where(t >= ph.release_at - 1e-12, fg.release_to, r_pos)
        r_f = np.where(t >= ph.grasp_at - 1e-12, fg.grasp_force, fg.touch_force)
        r_f = np.where(t >= ph.release_at - 1e-12, 0.0, r_f)
        for lp in (fg.pos, fg.frc):
            lp.runner = loop_controller(lp.design, lim)
        ts0 = time.perf_counter()
        tr = run_finger(t, fg.pos.model, fg.frc.model, fg.pos.runner, fg.frc.runner, fg.object_at, r_pos, r_f, k_rel,
                        lim, fg.unload_force, fg.computation_delay)
        sim_s = time.perf_counter() - ts0
        checks, metrics = _verify_finger(seq, fg, tr)
        metrics["qp"] = {name: _qp_stats(lp.runner) for name, lp in (("position", fg.pos), ("force", fg.frc))
                         if lp.design.runner is not None}
        passed = _finger_verdict(fg.name, checks, messages)
        log(f"  {fg.name}: {'pass' if passed else 'FAIL'}; position {fg.pos.family}, force {fg.frc.family}; contact "
            f"at {_g(metrics['contact_time_s'])} s, simulated in {sim_s * 1e3:.1f} ms")
        rows.append({"name": fg.name, "passed": passed, "object_at": fg.object_at, "position_unit": punit,
                     "force_unit": funit, "position_plant": fg.pos.plant.name,
                     "force_plant": fg.frc.plant.name, "position_controller": fg.pos.cert,
                     "force_controller": fg.frc.cert, "position_family": fg.pos.family, "force_family": fg.frc.family,
                     "computation_delay_samples": fg.computation_delay,
                     "position_plant_model": _model_row(fg.pos), "force_plant_model": _model_row(fg.frc),
                     "csv": f"{fg.name}.csv", "metrics": metrics, "requirements": [c.to_dict() for c in checks],
                     "simulation_ms": sim_s * 1e3})
        trajs.append(tr)
    contacts = [r["metrics"]["contact_time_s"] for r in rows]
    held = all(c is not None and c < ph.grasp_at for c in contacts)
    grip = requirement_check("gripper.all_fingers_touch_before_grasp", max(c if c is not None else math.inf
                                                                            for c in contacts), ph.grasp_at, "s",
                             detail="the last finger touches the object before grasp_at")
    if not grip.passed:
        messages.append(f"gripper: not every finger touches before grasp_at ({ph.grasp_at:g} s)")
    passed = all(r["passed"] for r in rows) and held
    cert = {"synth_version": __version__, "sequence": spath,
            "sequence_sha256": hashlib.sha256(path.read_bytes()).hexdigest(), "passed": bool(passed),
            "Ts": Ts, "duration_s": ph.duration, "actuator": {"min_V": seq.actuator.min, "max_V": seq.actuator.max},
            "model": "see synth.sim.hybrid: free deflection Gp v always, v = u delayed by the computation delay (none: "
                     "v = u); contact from the first approach sample with p >= object_at; then tip blocked at object_at, "
                     "F = max(0, Gf (v - u_c)) from rest, u_c the voltage at the strip at contact; at release_at the "
                     "force reference goes to 0 and position control takes over once F <= unload_force; released "
                     "contact ends when Gf (v - u_c) <= 0; each controller (any family) runs sample by sample, and a "
                     "bumpless switch starts the incoming one at the state whose first output is the previous applied "
                     "voltage (synth.sim.sample.bumpless_state: every non-integrating mode at its steady value, the "
                     "integrating mode -- a PID's or an LQR's integrator, an MPC's disturbance estimate -- taking up "
                     "the difference; an MPC's plan at that voltage, its QP's iterates reset)",
            "gripper_requirements": [grip.to_dict()], "fingers": rows, "wall_s": time.perf_counter() - t0}
    out = Path(out_dir) / path.stem
    with staged_directory(out) as tmp:
        for fg, tr in zip(fingers, trajs):
            write_text_atomic(tmp / f"{fg.name}.csv", csv_text({
                "t": tr.t, "mode": tr.mode, "contact": tr.contact, "r_position": tr.r_position, "position": tr.position,
                "free_deflection": tr.free_deflection, "r_force": tr.r_force, "force": tr.force, "u": tr.u}))
        write_json_atomic(tmp / "sequence.json", cert)
        sequence_plot(tmp / "sequence.png", [(f"{fg.name} (position {fg.pos.family}, force {fg.frc.family})",
                                              fg.object_at, fg.pos.plant.output_unit, fg.frc.plant.output_unit, tr)
                                             for fg, tr in zip(fingers, trajs)])
    return SequenceResult(spath, bool(passed), cert, messages, out)


# ---------------------------------------------------------------------------------------------------
# Position-only pick-hold-drop (Fig. 6-14): kind: position-sequence
# ---------------------------------------------------------------------------------------------------
@dataclass
class _PositionFinger:
    name: str
    position: object  # DesignProblem of the position spec
    design: object
    cert: str
    dc_gain: float     # output unit per V, of the nominal plant
    grasp_to: float    # output unit
    release_to: float  # output unit


def _load_position_sequence(spath: str, data, controllers: Path):
    seq = validate_document(PositionSequenceSpec, data, spath, SpecError, what="sequence")
    fingers, Ts = [], None
    for i, f in enumerate(seq.fingers):
        key = ("fingers", i, "position_spec")
        pos, des, lock = _design_for(f.position_spec, controllers, data, key, spath)
        if pos.plant.quantity != "position":
            raise SpecError(f"{f.name}: {f.position_spec} is a {pos.plant.quantity} controller (plant "
                            f"{pos.plant.name}); a position sequence needs a position controller",
                            position_of(data, key, spath))
        if des.runner is not None and (pos.u_min, pos.u_max) != (seq.actuator.min, seq.actuator.max):
            raise SpecError(f"{f.name}: the {des.family} of {f.position_spec} bounds the voltage to [{pos.u_min:g}, "
                            f"{pos.u_max:g}] V in its QP, the sequence's actuator is [{seq.actuator.min:g}, "
                            f"{seq.actuator.max:g}] V: they must be the same", position_of(data, key, spath))
        if Ts is None:
            Ts = pos.Ts
        if not math.isclose(pos.Ts, Ts):
            raise SpecError(f"{f.name}: {pos.plant.name} has Ts {pos.Ts:g} s, the others {Ts:g} s",
                            position_of(data, key, spath))
        k = float(pos.plant.dc_gain)
        if not math.isfinite(k) or k == 0:
            raise SpecError(f"{f.name}: plant {pos.plant.name} has no finite nonzero DC gain, so no position is "
                            "held at a steady voltage", position_of(data, key, spath))
        fingers.append(_PositionFinger(f.name, pos, des, lock, k, k * seq.phases.grasp_hold_voltage,
                                       k * seq.phases.release_hold_voltage))
    ph = seq.phases
    t = np.arange(int(math.floor(ph.duration / Ts + 1e-9)) + 1) * Ts
    k_g, k_r = (int(np.searchsorted(t, v - 1e-9)) for v in (ph.grasp_at, ph.release_at))
    for key, n in (("grasp_at", k_g), ("release_at", k_r - k_g), ("duration", t.size - k_r)):
        if n < 2:  # every phase is checked on its samples: the initial rest, the grasp step and the release step
            raise SpecError(f"phases.{key}: the phase before it (or, for duration, after release_at) holds {n} "
                            f"sample(s) at Ts = {Ts:g} s; it needs at least 2", position_of(data, ("phases", key), spath))
    return seq, data, fingers


def _verify_position_finger(seq, fg: _PositionFinger, tr):
    ph, rq = seq.phases, seq.requirements
    t, y, u = tr.t, tr.y, tr.u
    unit = fg.position.plant.output_unit
    N = len(t)
    k_g = int(np.searchsorted(t, ph.grasp_at - 1e-9))
    k_r = int(np.searchsorted(t, ph.release_at - 1e-9))
    step = abs(fg.grasp_to)
    checks, metrics = [], {}
    metrics["initial_error_max"] = float(np.max(np.abs(y[:k_g])))
    metrics["initial_u_max_V"] = float(np.max(np.abs(u[:k_g])))
    if rq.initial_error_max is not None:
        checks.append(requirement_check("initialise.position_error", 100.0 * metrics["initial_error_max"] / step,
                                        rq.initial_error_max, "%",
                                        detail=f"max |y| before grasp_at ({ph.grasp_at:g} s), % of the grasp step"))
    for label, k0, k1, start, value, srq in (("grasp", k_g, k_r, 0.0, fg.grasp_to, rq.grasp),
                                             ("release", k_r, N, fg.grasp_to, fg.release_to, rq.release)):
        sm = _step(t, y, k0, k1, start, value, srq, label, unit, checks, metrics)
        metrics[label]["undershoot_pct"] = sm.undershoot_pct
        if srq.undershoot_max is not None:
            checks.append(requirement_check(f"{label}.undershoot", sm.undershoot_pct, srq.undershoot_max, "%",
                                            detail=f"{label}: {start:g} -> {value:g} {unit} at {t[k0]:g} s"))
        if label == "grasp":
            ts = sm.settling_time_s if math.isfinite(sm.settling_time_s) else (t[k_r] - t[k_g])
            k_h = min(k_g + int(math.ceil(ts / (t[1] - t[0]))), k_r - 1)
            err = float(np.max(np.abs(y[k_h:k_r] - fg.grasp_to)))
            metrics["hold_from_s"] = float(t[k_h])
            metrics["hold_error_max"] = err
            metrics["u_hold_V"] = float(u[k_r - 1])
            if rq.hold_error_max is not None:
                checks.append(requirement_check("hold.position_error", 100.0 * err / step, rq.hold_error_max, "%",
                                                detail="max |y - grasp level| from the grasp step's settling to "
                                                       "release_at, % of the grasp step"))
    # what the cli's summary line reads: no contact and no controller switch in a position-only sequence
    metrics["contact_time_s"] = None
    metrics["switches"] = []
    lo, hi = seq.actuator.min, seq.actuator.max
    metrics["u_max_V"], metrics["u_min_V"] = float(np.max(u)), float(np.min(u))
    metrics["saturated_time_s"] = float(np.sum((u <= lo) | (u >= hi))) * float(t[1] - t[0])
    return checks, metrics


def _run_position_sequence(path: Path, seq, fingers, out_dir, t0: float, log) -> SequenceResult:
    spath = str(path)
    ph = seq.phases
    Ts = fingers[0].position.Ts
    N = int(math.floor(ph.duration / Ts + 1e-9)) + 1
    t = np.arange(N) * Ts
    rows, trajs, messages = [], [], []
    for fg in fingers:
        unit = fg.position.plant.output_unit
        r = np.where(t >= ph.grasp_at - 1e-9, fg.grasp_to, 0.0)
        r = np.where(t >= ph.release_at - 1e-9, fg.release_to, r)
        ts0 = time.perf_counter()
        lim = (seq.actuator.min, seq.actuator.max)
        if fg.design.runner is not None:  # an MPC: its QP law sample by sample (at its spec's limits, checked on load)
            tr = simulate_runner(fg.position.plant_ss(), fg.design.runner, t, r, u_limits=lim)
        else:
            tr = simulate(fg.position.plant_ss(), fg.design.controller, t, r, u_limits=lim,
                          anti_windup=fg.design.anti_windup)
        sim_s = time.perf_counter() - ts0
        checks, metrics = _verify_position_finger(seq, fg, tr)
        passed = _finger_verdict(fg.name, checks, messages)
        log(f"  {fg.name}: {'pass' if passed else 'FAIL'}; grasp {fg.grasp_to:.4g} {unit} "
            f"({ph.grasp_hold_voltage:g} V x {fg.dc_gain:.4g} {unit}/V), simulated in {sim_s * 1e3:.1f} ms")
        rows.append({"name": fg.name, "passed": passed, "position_unit": unit, "position_plant": fg.position.plant.name,
                     "position_controller": fg.cert,
                     "position_plant_model": {"num": fg.position.plant.num.tolist(),
                                              "den": fg.position.plant.den.tolist()},
                     "dc_gain": fg.dc_gain, "grasp_to": fg.grasp_to, "release_to": fg.release_to,
                     "csv": f"{fg.name}.csv", "metrics": metrics, "requirements": [c.to_dict() for c in checks],
                     "simulation_ms": sim_s * 1e3})
        trajs.append(tr)
    passed = all(r["passed"] for r in rows)
    cert = {"synth_version": __version__, "kind": "position-sequence", "sequence": spath,
            "sequence_sha256": hashlib.sha256(path.read_bytes()).hexdigest(), "passed": bool(passed),
            "Ts": Ts, "duration_s": ph.duration, "actuator": {"min_V": seq.actuator.min, "max_V": seq.actuator.max},
            "phases": {"grasp_at_s": ph.grasp_at, "grasp_hold_voltage_V": ph.grasp_hold_voltage,
                       "release_at_s": ph.release_at, "release_hold_voltage_V": ph.release_hold_voltage},
            "assumptions": list(seq.assumptions),
            "model": "each finger alone: its committed position controller on the nominal plant of its spec, true "
                     "saturation and back-calculation (synth.sim.closedloop); reference 0 before grasp_at, DC gain x "
                     "grasp_hold_voltage from grasp_at, DC gain x release_hold_voltage from release_at; no contact "
                     "or force model",
            "gripper_requirements": [], "fingers": rows, "wall_s": time.perf_counter() - t0}
    out = Path(out_dir) / path.stem
    with staged_directory(out) as tmp:
        for fg, tr in zip(fingers, trajs):
            write_text_atomic(tmp / f"{fg.name}.csv", csv_text({"t": tr.t, "r_position": tr.r, "position": tr.y,
                                                                "u": tr.u, "u_cmd": tr.u_cmd}))
        write_json_atomic(tmp / "sequence.json", cert)
        position_sequence_plot(tmp / "sequence.png", [(fg.name, fg.position.plant.name, fg.position.plant.output_unit, tr)
                                                      for fg, tr in zip(fingers, trajs)],
                               (seq.phases.grasp_at, seq.phases.release_at))
    return SequenceResult(spath, bool(passed), cert, messages, out)
