"""Read a spec file, check it against its plant, and build the design problem it describes."""
from __future__ import annotations

import hashlib
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..amplitude import AmplitudeLadder, choose_source
from ..errors import InputError, PlantError, SpecError
from ..analysis.load import load_windows
from ..plant.library import load_plant, with_input_delay
from ..project import find_root, plant_folders
from ..analysis.peaks import UnmodelledDynamics
from ..problem import DesignProblem, ResolvedRequirements, ScenarioData, UncertaintySample
from ..requirements import SCENARIO_FIELDS
from ..sim.reference import ReferenceEvent as SimEvent
from ..sim.reference import reference_signal, step_windows
from ..units import _QTY, UnitError, parse_quantity
from .schema import MAX_SAMPLES_TOTAL, Spec
from ..strict import validate_document
from ..yamlio import position_of, read_yaml

__all__ = ["load_spec", "build_problem", "load_problem"]


def load_spec(path: str | Path) -> tuple[Spec, object]:
    """Parse and validate a spec file.

    Returns
    -------
    spec : Spec
        The validated spec.
    document : CommentedMap
        The YAML document (with positions), for locating later errors.

    Raises
    ------
    SpecError
        With file, line and column of the first problem.
    """
    data = read_yaml(path, SpecError)
    if isinstance(data, dict) and data.get("kind") == "gripper-sequence":
        raise SpecError(f"{path} is a gripper sequence, not a spec: run 'synth sequence {path}'",
                        position_of(data, ("kind",), str(path)))
    spec = validate_document(Spec, data, str(path), SpecError, what="spec")
    return spec, data


def _plant_for(name: str, data, spath: str, key: tuple = ("plant",)):
    loc = position_of(data, key, spath)
    root = find_root(Path(spath).parent)
    try:
        folders = plant_folders(root)
    except InputError as exc:
        raise SpecError(exc.message, loc) from None
    if "/" in name or "\\" in name or name.endswith((".yaml", ".yml")):
        # a plant file is named relative to the spec's directory and stays inside the spec's project (the
        # nearest directory above it with a pyproject.toml; without one, the spec's directory), so a project
        # moves as a whole and a spec cannot read files elsewhere on the machine
        p = Path(name)
        home = Path(spath).parent.resolve()
        fence, what = (root, f"the project root ({root})") if root is not None else \
            (home, f"the spec's directory ({home}; no pyproject.toml above it marks a project root)")
        if p.is_absolute() or Path(name.replace("\\", "/")).is_absolute():
            raise SpecError(f"plant path {name!r} is absolute: give it relative to the spec's directory "
                            f"({home}), or name a plant by its name", loc)
        full = (home / p).resolve()
        if not full.is_relative_to(fence):
            raise SpecError(f"plant path {name!r} leaves {what}: keep plant files inside it, or name a plant by "
                            "its name", loc)
        target = full
    else:
        target = name
    try:
        return load_plant(target, folders)
    except PlantError as exc:
        if exc.location is None:
            raise SpecError(exc.message, loc) from None
        raise


def _with_unit(value) -> bool:
    """True when a spec value names its unit ("0.8 mm"): its meaning then rests on the plant's output unit."""
    m = _QTY.match(value) if isinstance(value, str) else None
    return bool(m and m.group(2))


def _out(value, unit: str, data, loc, spath) -> float:
    try:
        return parse_quantity(value, unit)
    except UnitError as exc:
        raise SpecError(f"{'.'.join(map(str, loc))}: {exc}", position_of(data, loc, spath)) from None


def _unmodelled(req, plants, data, spath: str):
    """The ``unmodelled_dynamics`` weight as fractions; every plant must state the band its weight starts from."""
    w = req.unmodelled_dynamics
    if w is None:
        return None
    for pl in plants:
        if pl.band_hz is None:
            raise SpecError(f"unmodelled_dynamics: plant {pl.name} states no identified_band_hz, so the weight has no band "
                            "to start from (add identified_band_hz to its plant file)",
                            position_of(data, ("requirements", "unmodelled_dynamics"), spath))
    return UnmodelledDynamics(w.in_band / 100.0, w.beyond / 100.0, float(w.from_))


def build_problem(spec: Spec, data, path: str | Path) -> DesignProblem:
    """Resolve a validated spec against its plant into a :class:`DesignProblem`.

    Checks what needs the plant: units of reference values, stability and
    properness of the plant, sample counts.
    """
    spath = str(path)
    named = []
    if spec.plant is not None:
        named.append((spec.plant, ("plant",)))
    for i, nm in enumerate(spec.plants or []):
        if nm != spec.plant:
            named.append((nm, ("plants", i)))
    plants = []
    for nm, key in named:
        pl = _plant_for(nm, data, spath, key)
        _check_designable(pl, data, key, spath)
        plants.append(pl)
    plant = plants[0]
    unit = plant.output_unit
    for pl, (_, key) in zip(plants[1:], named[1:]):
        _check_compatible(pl, plant, data, key, spath)
    # a computation delay is input dead time of every plant the controller runs on
    delay = computation_delay_samples(spec, data, spath, plant.Ts)
    plants = [with_input_delay(pl, delay) for pl in plants]
    plant = plants[0]
    req = spec.requirements
    te = None
    if req.tracking_error_max is not None:
        te = _out(req.tracking_error_max, unit, data, ("requirements", "tracking_error_max"), spath)
    glob = ResolvedRequirements(
        overshoot_max=req.overshoot_max, undershoot_max=req.undershoot_max, rise_time_max=req.rise_time_max,
        settling_time_max=req.settling_time_max, settling_band=req.settling_band,
        zero_steady_state_error=req.zero_steady_state_error, phase_margin_min=req.phase_margin_min,
        gain_margin_min=req.gain_margin_min, peak_sensitivity_max=req.peak_sensitivity_max,
        crossover_max=req.crossover_max, tracking_error_max=te, commanded_voltage_max=req.commanded_voltage_max,
        saturated_time_max=req.saturated_time_max, step_metrics=True,
        **_rig_limits(req, unit, data, ("requirements",), spath),
        complementary_peak_max=req.complementary_peak_max, disk_margin_min=req.disk_margin_min,
        noise_gain_max=req.noise_gain_max, unmodelled_dynamics=_unmodelled(req, plants, data, spath),
    )
    total = 0
    scenarios = []
    Ts = plant.Ts
    mf = getattr(spec.controller, "measurement_filter", None)
    if getattr(mf, "time_constant", None) is not None and mf.time_constant < Ts / 10:
        # a filter ten times faster than the sampling is below what the samples resolve (and its Tustin pole nears -1)
        raise SpecError(f"measurement_filter time_constant {mf.time_constant:g} s is below Ts/10 = {Ts / 10:g} s of "
                        f"plant {plant.name!r}: the filter would do nothing the samples can see",
                        position_of(data, ("controller", "measurement_filter", "time_constant"), spath))
    for i, sc in enumerate(spec.scenarios):
        N = int(math.floor(sc.duration / Ts + 1e-9)) + 1
        total += N
        if total > MAX_SAMPLES_TOTAL:
            raise SpecError(f"the scenarios add up to more than {MAX_SAMPLES_TOTAL} samples at Ts = {Ts:g} s; "
                            "shorten them", position_of(data, ("scenarios", i, "duration"), spath))
        t = np.arange(N) * Ts
        evs = [SimEvent(ev.at, _out(ev.value, unit, data, ("scenarios", i, "reference", j, "value"), spath), ev.ramp)
               for j, ev in enumerate(sc.reference)]
        devs = [SimEvent(ev.at, _out(ev.value, unit, data, ("scenarios", i, "disturbance", j, "value"), spath), ev.ramp)
                for j, ev in enumerate(sc.disturbance)]
        r = reference_signal(evs, t)
        d = reference_signal(devs, t) if devs else np.zeros(N)
        if sc.noise_std is not None:
            std = _out(sc.noise_std, unit, data, ("scenarios", i, "noise_std"), spath)
            if std < 0:
                raise SpecError("noise_std must not be negative", position_of(data, ("scenarios", i, "noise_std"), spath))
            noise = np.random.default_rng(sc.noise_seed).normal(0.0, std, N) if std > 0 else np.zeros(N)
        else:
            std = 0.0
            noise = np.zeros(N)
        wins = step_windows(evs, t)
        sr = sc.requirements
        rq = glob
        if sr is not None:
            over = {k: getattr(sr, k) for k in SCENARIO_FIELDS
                    if k not in ("tracking_error_max",) + _RIG_FIELDS and getattr(sr, k) is not None}
            if sr.tracking_error_max is not None:
                over["tracking_error_max"] = _out(sr.tracking_error_max, unit, data,
                                                  ("scenarios", i, "requirements", "tracking_error_max"), spath)
            over["step_metrics"] = sr.step_metrics
            over.update({k: v for k, v in _rig_limits(sr, unit, data, ("scenarios", i, "requirements"), spath).items()
                         if v is not None})
            rq = glob.replace(**over)
        rq, load, lev, lwin = _rig_scenario(sc, i, rq, std if sc.noise_std is not None else None, t, data, spath)
        if lev:  # a load event is an event: a step before it is judged up to its sample
            wins = [replace(w, k1=min([w.k1] + [lw.k0 for lw in lwin if lw.k0 > w.k0])) for w in wins]
        if not np.any(r != 0):
            raise SpecError(f"scenario {sc.name!r} has a reference that stays at zero: nothing to verify",
                            position_of(data, ("scenarios", i, "reference"), spath))
        scenarios.append(ScenarioData(name=sc.name, t=t, r=r, disturbance=d, noise=noise, noise_std=std,
                                      noise_seed=sc.noise_seed, windows=tuple(wins), requirements=rq,
                                      events=tuple(evs), load=load, load_events=lev, load_windows=lwin))
    _rig_spec_checks(spec, scenarios, data, spath)
    if spec.nominal is not None:
        _check_nominal(spec, Path(path), data, spath)
    uncertainty, design_members = _uncertainty(spec, data, spath, plants, delay)
    amp = spec.amplitude_checks
    source = choose_source(scenarios) if amp.check else None
    # an actuator range that excludes 0 V has no unsaturated step around the scenarios' levels: no ladder to draw
    ladder = AmplitudeLadder(source, tuple(amp.multiples)) if source is not None and spec.actuator.min < 0 < \
        spec.actuator.max else None
    raw = Path(path).read_bytes()
    assumed = [p.name for p in plants if p.output_unit_assumed]
    unit_assumption = _unit_assumption(spec, assumed, unit) if assumed else None
    return DesignProblem(
        spec_path=spath, spec_sha256=hashlib.sha256(raw).hexdigest(), spec=spec, plant=plant,
        u_min=spec.actuator.min, u_max=spec.actuator.max, requirements=glob, scenarios=tuple(scenarios),
        objective=spec.objective, controller=spec.controller, compare_with=spec.compare_with,
        expect_infeasible=tuple(spec.expect_infeasible),
        plants=tuple(plants), design_members=tuple(design_members), uncertainty=tuple(uncertainty),
        unit_assumption=unit_assumption, computation_delay_samples=delay, amplitude=ladder,
    )


def _check_nominal(spec: Spec, path: Path, data, spath: str) -> None:
    """``nominal:`` must name another spec of this folder whose plant is this spec's plant."""
    loc = position_of(data, ("nominal",), spath)
    other = path.parent / f"{spec.nominal}.yaml"
    if other.resolve() == path.resolve():
        raise SpecError("nominal: names this spec itself; name the spec of the nominal design of the same plant", loc)
    if not other.is_file():
        raise SpecError(f"nominal: {spec.nominal!r}: no spec {other.name} beside this one", loc)
    doc = read_yaml(other, SpecError)
    theirs = doc.get("plant") if isinstance(doc, dict) else None
    if theirs != spec.plant:
        raise SpecError(f"nominal: {spec.nominal!r} designs for plant {theirs!r}, this spec for {spec.plant!r}: the "
                        "price of robustness compares two designs of one plant", loc)


def _unit_assumption(spec: Spec, plants: list, unit: str) -> dict:
    """Which verdicts rest on an assumed output unit: those of every value the spec writes with that unit.

    A bare number is in the plant's output unit whatever that unit is, so the simulated loop does not
    depend on the assumption; a value written as "0.8 mm" means 0.8 mm only if the model's output
    really is in mm. A scenario whose reference, disturbance or noise names the unit therefore has
    every verdict resting on it (through the saturation, voltages and step metrics too); a tracking
    error limit that names it, the tracking-error verdicts it sets.
    """
    depends = []
    glob_te = _with_unit(spec.requirements.tracking_error_max)
    for sc in spec.scenarios:
        written = [f"reference[{j}]" for j, ev in enumerate(sc.reference) if _with_unit(ev.value)]
        written += [f"disturbance[{j}]" for j, ev in enumerate(sc.disturbance) if _with_unit(ev.value)]
        if _with_unit(sc.noise_std):
            written.append("noise_std")
        if written:
            depends.append({"scenario": sc.name, "verdicts": "every requirement of the scenario",
                            "written_with_unit": written})
            continue
        sr = sc.requirements
        own = sr is not None and sr.tracking_error_max is not None
        if (own and _with_unit(sr.tracking_error_max)) or (not own and glob_te):
            depends.append({"scenario": sc.name, "verdicts": "tracking_error",
                            "written_with_unit": ["tracking_error_max"]})
    return {"plants": list(plants), "output_unit": unit,
            "statement": f"the output unit {unit!r} of {', '.join(plants)} is assumed (its source does not state it; "
                         "the plant file's notes say why)",
            "depends": depends,
            "independent": "every verdict not listed under depends (the values behind it are bare numbers in the "
                           "model's output unit, or percentages, times and angles)"}


def _check_compatible(plant, nominal, data, key, spath) -> None:
    """One controller needs one output unit and one sample time across every plant it is checked on."""
    if plant.output_unit != nominal.output_unit or not math.isclose(plant.Ts, nominal.Ts):
        raise SpecError(f"plant {plant.name!r} ({plant.output_unit}, Ts {plant.Ts:g} s) does not match the nominal "
                        f"plant {nominal.name!r} ({nominal.output_unit}, Ts {nominal.Ts:g} s): one controller needs one "
                        "output unit and one sample time", position_of(data, key, spath))


def _check_designable(plant, data, key, spath) -> None:
    if plant.output_unit == "unknown":
        raise SpecError(f"plant {plant.name!r} has no stated output unit, so the spec's values cannot be checked; "
                        "the tool does not design against it", position_of(data, key, spath))
    unstable = [f for f in plant.checks if f.check == f"stability[{plant.form_used}]" and f.severity == "error"]
    if unstable:
        raise SpecError(f"plant {plant.name!r} is unstable ({unstable[0].message}); its published data is suspect "
                        "and the tool does not design against it", position_of(data, key, spath))


def _uncertainty(spec: Spec, data, spath: str, plants: list, delay: int = 0):
    """Draw every uncertainty set's members; the first ``design_samples`` of each join synthesis."""
    from ..plant.uncertainty import perturbed_plants
    sets, design = [], []
    by_name = {p.name: p for p in plants}
    for i, u in enumerate(spec.uncertainty):
        key = ("uncertainty", i)
        if u.of is None:
            base = plants[0]
        elif u.of in by_name:
            base = by_name[u.of]
        else:
            base = _plant_for(u.of, data, spath, key + ("of",))
            _check_compatible(base, plants[0], data, key + ("of",), spath)
            base = with_input_delay(base, delay)
        if u.perturb == "interval" and base.interval is None:
            raise SpecError(f"uncertainty set {u.label!r}: plant {base.name!r} has no interval form; name one that "
                            "does with of: (e.g. ipmc-interval)", position_of(data, key + ("perturb",), spath))
        if u.perturb == "rounding" and base.form_used == "ct_interval_tf":
            raise SpecError(f"uncertainty set {u.label!r}: plant {base.name!r} uses its ct_interval_tf form, whose "
                            "printed numbers are coefficient bounds, not coefficients: there are no digits to round; "
                            "sample the boxes with perturb: interval", position_of(data, key + ("perturb",), spath))
        if u.perturb == "rounding" and u.form == "zpk" and base.zpk_table is None:
            raise SpecError(f"uncertainty set {u.label!r}: plant {base.name!r} prints no pole/zero table (published.zpk) "
                            "whose digits form: zpk could round", position_of(data, key + ("form",), spath))
        if u.perturb == "rounding" and u.form == "tf" and base.form_used != "tf":
            raise SpecError(f"uncertainty set {u.label!r}: plant {base.name!r} uses its {base.form_used} form; rounding "
                            "the digits of its tf form is not supported (leave form: out to round the form it uses)",
                            position_of(data, key + ("form",), spath))
        amount = None if u.amount is None else u.amount / 100.0
        members = perturbed_plants(base, u.perturb, u.samples, u.seed, amount=amount, digits=u.digits, form=u.form)
        # the design stream, a stream of its own so that the verification sample stays independent of what was
        # designed on: its first design_samples members join synthesis, the next design_pool are the pool
        drawn = perturbed_plants(base, u.perturb, u.design_samples + u.design_pool, u.seed, amount=amount,
                                 digits=u.digits, stream="design", form=u.form) if u.design_samples + u.design_pool else []
        sets.append(UncertaintySample(u.label, u, base.name, tuple(members), base, tuple(drawn[u.design_samples:])))
        if u.design_corners:
            from ..plant.uncertainty import corner_plants
            design.extend(corner_plants(base, u.perturb, amount))
        design.extend(drawn[:u.design_samples])
    return sets, design


# ---------------------------------------------------------------------------------------------------
# What a rig needs: computation delay, sensor-noise voltage, load disturbances
# ---------------------------------------------------------------------------------------------------
_RIG_FIELDS = ("input_noise_rms_max", "peak_error_max", "iae_max", "recovery_time_max")
_LOAD_FIELDS = ("peak_error_max", "iae_max", "recovery_time_max")


def computation_delay_samples(spec: Spec, data, spath: str, Ts: float) -> int:
    """The spec's ``computation_delay`` in whole samples at ``Ts`` (s): '1 sample', '2 samples' or a multiple of Ts.

    Raises
    ------
    SpecError
        A bare number, a negative delay, or a time that is not a whole number of samples (located).
    """
    import re
    v = spec.computation_delay
    if v is None:
        return 0
    loc = position_of(data, ("computation_delay",), spath)
    expect = "expected '<N> samples' (whole samples) or a multiple of the sample time such as '0.01 s'"
    if isinstance(v, bool) or not isinstance(v, str):
        raise SpecError(f"computation_delay: write its unit: {expect}", loc)
    m = re.fullmatch(r"\s*([-+]?[0-9]+)\s*samples?\s*", v)
    if m:
        n = float(m.group(1))
    else:
        try:
            n = parse_quantity(v, "s") / Ts
        except UnitError as exc:
            raise SpecError(f"computation_delay: {exc} ({expect})", loc) from None
        if abs(n - round(n)) > 1e-9 * max(1.0, abs(n)):
            raise SpecError(f"computation_delay {v} is {n:.6g} samples at Ts = {Ts:g} s, not a whole number: "
                            "give a multiple of the sample time", loc)
    if n < 0:
        raise SpecError(f"computation_delay must not be negative ({v})", loc)
    if n > 10000:
        raise SpecError(f"computation_delay of {int(round(n))} samples: expected 0 to 10000 samples", loc)
    return int(round(n))


def _iae_limit(value, unit: str, data, loc, spath) -> float:
    """An IAE limit in output unit x s: a number, or '0.05 mm s' (also 'mm*s')."""
    import re
    if isinstance(value, str):
        m = re.fullmatch(r"\s*(.*?)\s*[*·]?\s*s\s*", value)
        if m and m.group(1):
            value = m.group(1)
    v = _out(value, unit, data, loc, spath)
    if not v > 0:
        raise SpecError(f"{'.'.join(map(str, loc))}: must be positive", position_of(data, loc, spath))
    return v


def _rig_limits(req, unit: str, data, where: tuple, spath: str) -> dict:
    """The rig requirements of a requirements block as numbers (V, output unit, output unit x s, s)."""
    out = {"input_noise_rms_max": req.input_noise_rms_max, "recovery_time_max": req.recovery_time_max}
    for k in ("peak_error_max", "recovery_band"):
        v = getattr(req, k)
        out[k] = None if v is None else _out(v, unit, data, where + (k,), spath)
        if out[k] is not None and not out[k] > 0:
            raise SpecError(f"{k} must be positive", position_of(data, where + (k,), spath))
    out["iae_max"] = None if req.iae_max is None else _iae_limit(req.iae_max, unit, data, where + ("iae_max",), spath)
    return out


def _rig_scenario(sc, i: int, rq: ResolvedRequirements, noise_std, t, data, spath: str):
    """A scenario's load signal and the rig requirements that apply to it.

    A requirement the scenario's own block sets needs what it judges (noise_std, load events); one
    from the spec's ``requirements:`` applies to the scenarios that have it. Returns the resolved
    requirements, the load (V per sample, or None), the load events ((at s, value V), ...) and
    their windows (:func:`synth.analysis.load.load_windows`).
    """
    own = sc.requirements
    where = ("scenarios", i, "requirements")
    if noise_std is None and rq.input_noise_rms_max is not None:
        if own is not None and own.input_noise_rms_max is not None:
            raise SpecError(f"scenario {sc.name!r}: input_noise_rms_max needs the scenario's noise_std (the sensor "
                            "noise it judges)", position_of(data, where + ("input_noise_rms_max",), spath))
        rq = rq.replace(input_noise_rms_max=None)
    if not sc.load:
        set_here = [k for k in _LOAD_FIELDS if own is not None and getattr(own, k) is not None]
        if set_here:
            raise SpecError(f"scenario {sc.name!r}: {set_here[0]} judges the response to load events, and the "
                            "scenario has none (add load: [{at: ..., value: ...}])",
                            position_of(data, where + (set_here[0],), spath))
        return rq.replace(**{k: None for k in _LOAD_FIELDS}), None, (), ()
    if rq.recovery_time_max is not None and rq.recovery_band is None:
        key = where if own is not None and own.recovery_time_max is not None else ("requirements",)
        raise SpecError(f"scenario {sc.name!r}: recovery_time_max needs recovery_band (the band |r - y| must stay "
                        "within, in the output unit)", position_of(data, key + ("recovery_time_max",), spath))
    lev = tuple((float(ev.at), float(ev.value)) for ev in sc.load)
    load = reference_signal([SimEvent(a, v) for a, v in lev], t)
    # each event is judged until the scenario's next event of any kind (synth.analysis.load)
    windows = load_windows(lev, [ev.at for ev in sc.reference] + [ev.at for ev in sc.disturbance], t)
    return rq, load, lev, windows


def _rig_spec_checks(spec: Spec, scenarios: list, data, spath: str) -> None:
    """Spec-level rig requirements must judge something: a scenario with noise_std, one with load events."""
    req = spec.requirements
    if req.input_noise_rms_max is not None and not any(sc.noise_std is not None for sc in spec.scenarios):
        raise SpecError("input_noise_rms_max needs a scenario with noise_std (the sensor noise it judges)",
                        position_of(data, ("requirements", "input_noise_rms_max"), spath))
    loads = any(sc.load_events for sc in scenarios)
    for k in _LOAD_FIELDS:
        if getattr(req, k) is not None and not loads:
            raise SpecError(f"{k} judges the response to load events, and no scenario has any (add load: "
                            "[{at: ..., value: ...}] to a scenario)", position_of(data, ("requirements", k), spath))
    if spec.objective == "load_iae" and not loads:
        raise SpecError("objective load_iae needs a scenario with load events", position_of(data, ("objective",), spath))


def load_problem(path: str | Path) -> DesignProblem:
    """Read a spec file and build its design problem (both steps of this module)."""
    spec, data = load_spec(path)
    return build_problem(spec, data, path)
