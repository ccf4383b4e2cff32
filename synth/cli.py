"""The ``synth`` command line: a thin layer over :mod:`synth.pipeline` and the analysis modules.

Exit status: 0 success, 1 a spec that was compiled or verified but not met,
2 invalid input (one message on stderr, no traceback unless ``--debug``).
"""
from __future__ import annotations

import argparse
import math
import signal
import sys
from pathlib import Path

from .errors import InputError, SynthError
from .jsonio import dumps

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        self.print_usage(sys.stderr)
        raise InputError(f"{self.prog}: {message}")


def _floats(text: str, what: str) -> list[float]:
    try:
        vals = [float(x) for x in text.replace(",", " ").split()]
    except ValueError:
        raise InputError(f"--{what}: expected numbers separated by spaces, found {text!r}") from None
    if not vals:
        raise InputError(f"--{what}: expected at least one coefficient")
    if not all(math.isfinite(v) for v in vals):
        raise InputError(f"--{what}: coefficients must be finite")
    return vals


def _band(p) -> str:
    return f"{p.band_hz[0]:g}-{p.band_hz[1]:g} Hz" if p.band_hz else "not stated"


def cmd_plants(args) -> int:
    from .plant.library import load_plant, plant_index
    from .project import find_root, plant_folders
    folders = plant_folders(find_root())
    index = plant_index(folders)  # every plant reachable by name from here, and where it comes from
    names = [args.name] if args.name else sorted(index)
    plants = [load_plant(n, folders) for n in names]
    origin = {n: index[n][1] if n in index else "file" for n in names}
    if args.json:
        out = []
        for p, n in zip(plants, names):
            out.append({
                "name": p.name, "origin": origin[n], "file": p.path,
                "description": p.description, "quantity": p.quantity, "Ts": p.Ts,
                "input_unit": p.input_unit, "output_unit": p.output_unit,
                "output_unit_assumed": p.output_unit_assumed, "form_used": p.form_used,
                "use_reason": p.use_reason,
                "num": [float(v) for v in p.num], "den": [float(v) for v in p.den],
                "poles": [[float(z.real), float(z.imag)] for z in p.poles()],
                "zeros": [[float(z.real), float(z.imag)] for z in p.zeros()],
                "dc_gain": p.dc_gain, "identified_band_hz": list(p.band_hz) if p.band_hz else None,
                "open_loop": p.open_loop, "input_delay_samples": p.input_delay_samples,
                "poles_on_or_outside_unit_circle": [[float(z.real), float(z.imag)] for z in p.poles()
                                                    if abs(z) >= 1 - 1e-9],
                "source": p.provenance,
                "sources": p.source, "notes": list(p.notes), "sha256": p.sha256,
                "checks": [f.to_dict() for f in p.checks],
            })
        print(dumps(out))
        return 0
    if not args.name:
        print("plants reachable by name here: " + "; ".join(f"{f.origin} {f.path}" for f in folders))
    for p, n in zip(plants, names):
        print(f"{p.name:30s} {origin[n]:8s} {p.quantity:8s} {p.output_unit:>7s}/V  Ts {p.Ts:g} s  order {len(p.den) - 1}  "
              f"DC {p.dc_gain:.4g}  band {_band(p)}  form {p.form_used}"
              + (f"  open loop {p.open_loop}" if p.open_loop != "stable" else "")
              + (f"  delay {p.input_delay_samples} samples" if p.input_delay_samples else "")
              + (f"  output unit {p.output_unit} ASSUMED (see its notes)" if p.output_unit_assumed else ""))
        if args.name:
            print(f"  {p.description}\n  source: {p.provenance}\n  uses {p.form_used!r}: {p.use_reason}")
            for n in p.notes:
                print(f"  note: {n}")
            for f in p.checks:
                print(f"  [{f.severity}] {f.message}")
        else:
            bad = [f for f in p.checks if f.severity != "info"]
            for f in bad:
                print(f"    [{f.severity}] {f.message}")
    return 0


def cmd_analyze(args) -> int:
    from .analysis.loop import analyze_loop
    from .plant.library import load_plant
    p = load_plant(args.plant)
    num = _floats(args.num, "num") if args.num is not None else [1.0]
    den = _floats(args.den, "den") if args.den is not None else [1.0]
    if (args.num is None) != (args.den is None):
        raise InputError("--num and --den go together")
    if den[0] == 0:
        raise InputError("--den: the leading coefficient must be nonzero")
    if len(num) > len(den):
        raise InputError("--num/--den: the controller is improper (numerator degree above denominator degree)")
    try:
        a = analyze_loop(p.num, p.den, num, den, p.Ts, p.band_hz, settling_band_pct=args.band)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    d = a.to_dict()
    d = {"plant": p.name, "Ts": p.Ts, "controller": {"num": num, "den": den}, **d}
    from .analysis.gain_interval import gain_interval
    import numpy as np
    gi = gain_interval(np.polymul(num, p.num), np.polymul(den, p.den), p.Ts)
    d["gain_interval"] = gi.to_dict() if gi is not None else None
    if args.json:
        print(dumps(d))
        return 0
    print(f"loop C*G with plant {p.name} (Ts {p.Ts:g} s, identified band {_band(p)})")
    print(f"  closed loop {'stable' if a.stable else 'UNSTABLE'}; max |pole| = "
          f"{max(abs(z) for z in a.closed_loop_poles) if len(a.closed_loop_poles) else 0:.6f}")
    m = a.margins
    if m.crossovers:
        for c in m.crossovers:
            print(f"  gain crossover {c.hz:10.5g} Hz  phase margin {c.phase_margin_deg:8.2f} deg"
                  f"{'  (outside the identified band)' if c.in_band is False else ''}")
        print(f"  phase margin (smallest |PM|): {m.phase_margin_deg:.2f} deg at {m.gain_crossover_hz:.5g} Hz")
    else:
        print("  |L| never crosses 1: phase margin infinite")
    if m.phase_crossovers:
        for c in m.phase_crossovers:
            print(f"  phase crossover {c.hz:9.5g} Hz  gain margin {c.gain_margin_db:8.2f} dB")
    else:
        print("  no phase crossover: gain margin infinite")
    print(f"  peak sensitivity Ms = {m.peak_sensitivity:.4g} at {m.peak_sensitivity_hz:.4g} Hz; guarantees gain in "
          f"[{m.sensitivity_disk_gain_range[0]:.3g}, {m.sensitivity_disk_gain_range[1]:.3g}] and phase +/- "
          f"{m.sensitivity_disk_phase_margin_deg:.1f} deg")
    if a.peaks is not None:
        k = a.peaks
        print(f"  complementary peak Mt = {k.complementary_peak:.4g} at {k.complementary_peak_hz:.4g} Hz; balanced disk "
              f"margin alpha = {k.disk_margin_alpha:.4g} (phase +/- {k.disk_margin_deg:.1f} deg, gain "
              f"[{k.disk_margin_gain_db[0]:.3g}, {k.disk_margin_gain_db[1]:.3g}] dB) at {k.disk_margin_hz:.4g} Hz; "
              f"noise gain max |C S| = {k.noise_gain:.4g} V per {p.output_unit} at {k.noise_gain_hz:.4g} Hz")
    if gi is not None:
        ends = ", ".join(f"{side} at {hz:.5g} Hz" for side, hz in (("lower end", gi.low_hz), ("upper end", gi.high_hz))
                         if hz is not None)
        print(f"  stable for every plant-gain factor in ({_fmt(gi.low, 6)}, {_fmt(gi.high, 6)})"
              f"{f' (phase crossovers: {ends})' if ends else ''}")
    if a.step is not None:
        s = a.step
        print(f"  unit step (unsaturated, {args.band:g} % band): overshoot {s.overshoot_pct:.2f} %, rise "
              f"{s.rise_time_s:.4g} s, settling {s.settling_time_s:.4g} s, steady state {a.steady_state:.6g}")
    return 0


def cmd_explain(args) -> int:
    from .explain import explain, explain_text
    x = explain(args.spec)
    print(dumps(x) if args.json else explain_text(x))
    return 0


def cmd_schema(args) -> int:
    from .certificate import Certificate
    from .plant.schema import PlantFile
    from .spec.schema import Spec
    if args.plant and args.certificate:
        raise InputError("--plant and --certificate: choose one")
    model, title = ((PlantFile, "synth plant file") if args.plant else
                    (Certificate, "synth certificate") if args.certificate else (Spec, "synth spec"))
    schema = model.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = title
    print(dumps(schema))
    return 0


def _fmt(x, nd=3):
    if isinstance(x, str):  # "inf" as certificates write it
        return x
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{nd}g}"


def _solve_task(task):
    """Worker side of a batch compile: solve one loaded problem (no files read or written)."""
    from .pipeline import solve_problem
    stem, problem, physical_limit, limit_cache, figures, lock, relock, resolve = task
    try:
        return solve_problem(problem, log=lambda s: print(f"{stem}: {s.strip()}", file=sys.stderr),
                             physical_limit=physical_limit, limit_cache=limit_cache, figures=figures,
                             lock=lock, relock=relock, resolve=resolve)
    except InputError as exc:  # located input errors travel back as values, not as a crashed batch
        return exc


def _results(args):
    """Compile every spec; yields (spec, CompileResult or InputError) in spec order.

    Specs are read and checked here (bad input is reported at once, with its location);
    the solves run on the executor (this process, ``--jobs`` local processes or the Dask
    cluster of ``--dask``); outputs and lock files are written here, so a remote worker
    needs neither the repository nor write access to it.
    """
    from tqdm import tqdm
    from .executor import open_executor
    from .lock import read_lock
    from .report.outputs import write_compiled
    from .spec.load import load_problem
    controllers = None if args.no_lock else args.controllers
    bar = tqdm(total=len(args.specs), desc="compile", unit="spec", file=sys.stderr,
               disable=len(args.specs) < 2 or not sys.stderr.isatty())
    jobs = args.jobs if len(args.specs) > 1 else 1
    try:
        # the pool first: its workers import what a solve needs while the specs are read here
        with open_executor(jobs, args.dask, getattr(args, "dask_timeout_s", 10.0),
                           preload=("synth.pipeline", "synth.report.plots")) as ex:
            if ex.kind != "serial":
                print(f"compiling {len(args.specs)} spec(s) on {ex.describe()}", file=sys.stderr)
            # bounds of the physical limit are properties of plant and step: reuse those the locks hold
            from .diagnosis import load_limit_cache
            cache = load_limit_cache(args.controllers)
            loaded = []

            def tasks():  # each spec read, then shipped at once (a pool starts on it while the next is read)
                for spec in args.specs:
                    try:
                        pr = load_problem(spec)
                    except InputError as exc:
                        loaded.append((spec, exc))
                        continue
                    loaded.append((spec, pr))
                    stem = Path(spec).stem
                    lock = None if controllers is None else read_lock(Path(controllers) / f"{stem}.json")
                    yield (stem, pr, not args.no_physical_limit, cache, not args.no_report, lock, args.relock,
                           args.resolve)

            outcomes = iter(ex.map(_solve_task, tasks()))
            for spec, pr in loaded:
                if isinstance(pr, InputError):
                    bar.update(1)
                    yield spec, pr
                    continue
                if ex.kind == "serial":
                    print(f"compiling {spec}", file=sys.stderr)
                outcome = next(outcomes)
                try:
                    res = outcome if isinstance(outcome, InputError) else \
                        write_compiled(spec, pr, outcome, args.out, controllers, not args.no_report)
                except InputError as exc:
                    res = exc
                bar.update(1)
                yield spec, res
    finally:
        bar.close()


def cmd_compile(args) -> int:
    worst = 0
    rows = []
    certs = []
    rms = {}  # stem -> {scenario: rms voltage}, for the index (measured here, so no CSV is read back)
    _resolve_executor(args)
    for spec, res in _results(args):
        if isinstance(res, InputError):
            print(f"error: {res}", file=sys.stderr)
            worst = max(worst, 2)
            rows.append({"spec": spec, "passed": False, "error": str(res)})
            continue
        c = res.certificate
        rms[Path(spec).stem] = res.u_rms_V
        summ = c["verification"]["summary"]
        verdict = "PASS" if res.passed else ("INFEASIBLE (as expected)" if res.expected_infeasible_ok else "FAIL")
        timing = c.get("timing", {})
        solve_s = timing.get("solve_s") or 0.0
        took = (f"up to date, verified {timing['verify_s']:.2f} s" if "verify_s" in timing else f"solve {solve_s:.2f} s")
        print(f"{spec}: {verdict}  settling {_fmt(summ['settling_time_s_worst'])} s, overshoot "
              f"{_fmt(summ['overshoot_pct_worst'])} %, rise {_fmt(summ['rise_time_s_worst'])} s, PM "
              f"{_fmt(summ['phase_margin_deg_worst'])} deg, |u| <= {_fmt(summ['u_peak_V'])} V, {took}")
        for m in res.messages:
            print(f"  {'diagnosis' if res.expected_infeasible_ok else 'not met'}: {m}")
        ua = c.get("output_unit_assumption")
        if ua:
            dep = "; ".join(f"{d['scenario']}: {d['verdicts']}" for d in ua["depends"]) or "no verdict"
            print(f"  assumption: {ua['statement']}; resting on it: {dep}")
        comp = c.get("comparison")
        if comp:
            pub = comp["published"]
            print(f"  vs {pub['name']} ({pub['source']}): " + ", ".join(
                f"{r['metric'].replace('_worst', '')} {_fmt(r['design'])} vs {_fmt(r['published'])} {r['unit']}"
                for r in comp["table"]) + ("" if pub["passed"] else f"; published controller fails {len(pub['failures'])} requirement(s)"))
        for o in c.get("other_designs", []):
            print(f"  vs {o['family']} design {o['spec']}: settling {_fmt(o.get('settling_time_s_worst'))} s, overshoot "
                  f"{_fmt(o.get('overshoot_pct_worst'))} %, PM {_fmt(o.get('phase_margin_deg_worst'))} deg")
        if c.get("price_of_robustness"):
            from .report.pages import robustness_price_text
            print(f"  {robustness_price_text(c)}")
        lockfile = f"{args.controllers}/{Path(spec).stem}.json"
        print(f"  wrote {res.out_dir}/controller.json" + (f" and {lockfile}" if res.lock_written else ""))
        _print_lock(res, lockfile)
        if not res.ok:
            worst = max(worst, 1)
        from .report.build import binding_requirement
        # the summary first: its own "passed" (the scenarios') must not override the verdict's
        rows.append({**summ, "spec": spec, "passed": res.passed, "expected_infeasible_ok": res.expected_infeasible_ok,
                     "family": c.get("controller", {}).get("type"),
                     "binding": binding_requirement(c),
                     "solve_s": solve_s if "verify_s" not in timing else timing["verify_s"], "not_met": res.messages,
                     # measured in the process that solved it; never in the lock (a lock must be reproducible)
                     "compile_s": c.get("timing", {}).get("wall_s"),
                     "lock": None if res.lock is None else ("kept" if res.lock.action == "keep" else
                                                            "written" if res.lock_written else "not written"),
                     "engine_regression": None if res.lock is None else res.lock.regression})
        certs.append((spec, c))
    for spec, err in [(r["spec"], r["error"]) for r in rows if "error" in r]:
        certs.append((spec, err))
    if not args.no_report and any("error" not in r for r in rows):
        _write_index(args, {Path(r["spec"]).stem: r["compile_s"] for r in rows if "error" not in r},
                     {Path(r["spec"]).stem: r["spec"] for r in rows}, rms)
    if args.junit:
        from .report.junit import write_junit
        write_junit(args.junit, certs)
    if args.json:
        print(dumps(rows))
    elif len(rows) > 1:
        _summary_table(rows)
    return worst


def _write_index(args, compile_s: dict, specs: dict, rms: dict) -> None:
    """build/index.html and index.md with each plant's ranking; the missing or stale yields counted on ``--jobs``."""
    from .executor import open_executor
    from .report.build import write_index
    from .report.ranking import YIELD_FILE, stale_yields
    ctl = None if args.no_lock else Path(args.controllers)
    todo = []
    if ctl is not None and (ctl / YIELD_FILE).is_file():
        todo = stale_yields(ctl, {f.parent.name for f in Path(args.out).glob("*/controller.json")})
    if todo:
        print(f"counting the yield under gain +/-20 % of {len(todo)} committed design(s): {', '.join(todo)}",
              file=sys.stderr)
    # a pool only when there is more than one yield to count: starting one costs more than a PID's 100 members
    with open_executor(args.jobs if len(todo) > 1 else 1, args.dask if todo else None,
                       getattr(args, "dask_timeout_s", 10.0)) as ex:
        idx = write_index(Path(args.out), ctl, compile_s, ex, specs, log=lambda s: print(s, file=sys.stderr),
                          scenario_rms=rms)
    print(f"index: {idx}", file=sys.stderr)


def _print_lock(res, lockfile: str) -> None:
    """What the compile did with the committed lock: kept (and why), rewritten (the numbers that changed), or neither."""
    d = res.lock
    if d is None:
        return
    if d.action == "keep":
        print(f"  {lockfile} kept: {d.reason}")
    elif res.lock_written:
        changes = f": {', '.join(d.changes)}" if d.changes else ""
        print(f"  {lockfile} rewritten ({d.reason}){changes}")
    elif d.reason in ("no lock was committed",):
        print(f"  {lockfile} not written: the design did not verify")
    else:
        print(f"  {lockfile} not replaced: the fresh design did not verify ({d.reason})")
    if d.regression:
        print(f"  engine regression: {d.regression}; the committed lock stays")


def _summary_table(rows):
    print()
    # time: the solve's, or for an up-to-date lock the re-verification's (each spec's share of the compile)
    print(f"{'spec':34s} {'family':7s} {'verdict':11s} {'settling s':>10s} {'PM deg':>7s} {'time s':>8s}  binding")
    for r in rows:
        if "error" in r:
            print(f"{Path(r['spec']).stem:34s} {'-':7s} {'ERROR':11s}")
            continue
        verdict = "pass" if r["passed"] else ("infeasible" if r["expected_infeasible_ok"] else "NOT MET")
        print(f"{Path(r['spec']).stem:34s} {str(r['family']):7s} {verdict:11s} {_fmt(r['settling_time_s_worst']):>10s} "
              f"{_fmt(r['phase_margin_deg_worst']):>7s} {r['solve_s']:8.2f}  {r['binding'] or '-'}")


def cmd_rank(args) -> int:
    """``synth rank``: count the missing or stale yields of the committed designs and print each plant's choice."""
    _resolve_executor(args)
    import json
    import time
    from .executor import open_executor
    from .report.ranking import YIELD_FILE, plant_groups, stale_yields, update_yields
    ctl = Path(args.controllers)
    if not ctl.is_dir():
        raise InputError(f"{ctl}: no such directory of lock certificates")
    t0 = time.perf_counter()
    todo = stale_yields(ctl)
    if todo:
        print(f"counting the yield of {len(todo)} design(s): {', '.join(todo)}", file=sys.stderr)
    with open_executor(args.jobs if todo else 1, args.dask, args.dask_timeout_s, preload=("synth.pipeline",)) as ex:
        data, done = update_yields(ctl, executor=ex, log=lambda s: print(s, file=sys.stderr))
    print(f"{ctl / YIELD_FILE}: {len(data['entries'])} entries, {len(done)} counted now "
          f"({time.perf_counter() - t0:.1f} s)")
    certs = {f.stem: json.loads(f.read_text(encoding="utf-8")) for f in sorted(ctl.glob("*.json"))}
    groups, left = plant_groups(certs, data["entries"])
    for g in groups:
        print(g["choice"])
    for stem, why in left:
        print(f"not ranked: {stem}: {why}")
    return 0


def cmd_report(args) -> int:
    from .report.build import report_from_directory, write_index
    parents = []
    for d in args.dirs:
        print(f"wrote {report_from_directory(d, index=False)}")
        if Path(d).resolve().parent not in parents:
            parents.append(Path(d).resolve().parent)
    for b in parents:  # each index once, however many of its specs were regenerated
        print(f"wrote {write_index(b, args.controllers, log=lambda s: print(s, file=sys.stderr))}")
    return 0


def _resolve_executor(args, default_jobs=lambda: 1) -> None:
    """Fill ``args.jobs`` and ``args.dask`` from the flags, else from [tool.synth] in ./pyproject.toml, else
    ``default_jobs()``."""
    from .executor import project_config
    # [tool.synth] of the project the (first) spec belongs to; without a spec, of the current directory's
    here = (getattr(args, "specs", None) or [getattr(args, "spec", None) or "."])[0]
    cfg = project_config(Path(here).parent if Path(here).is_file() else here) if args.jobs is None or not args.dask \
        else {}
    if args.jobs is None:
        args.jobs = cfg["jobs"] if "jobs" in cfg else default_jobs()
        if not isinstance(args.jobs, int) or isinstance(args.jobs, bool):
            raise InputError("pyproject.toml [tool.synth] jobs must be an integer")
    if args.jobs < 1:
        raise InputError("--jobs must be at least 1")
    if not args.dask:
        args.dask = cfg.get("dask")
        if args.dask is not None and not isinstance(args.dask, str):
            raise InputError("pyproject.toml [tool.synth] dask must be a string such as 'tcp://host:8786'")
    args.dask_timeout_s = cfg.get("dask_timeout_s", 10.0)
    if isinstance(args.dask_timeout_s, bool) or not isinstance(args.dask_timeout_s, (int, float)) \
            or not args.dask_timeout_s > 0:
        raise InputError("pyproject.toml [tool.synth] dask_timeout_s must be a positive number of seconds")


def cmd_robust(args) -> int:
    from .robust import default_jobs, parse_perturbation, robustness_report
    _resolve_executor(args, lambda: default_jobs(args.spec, args.controllers, args.samples))
    from .executor import open_executor
    kind, amount, digits = parse_perturbation(args.perturb)
    # the workers import the member verification (and python-control, which rebuilding an MPC needs: a second of
    # CPU) while this process loads the spec and the certificate and draws the members
    with open_executor(args.jobs, args.dask, args.dask_timeout_s, preload=("synth.verify.montecarlo", "control")) as ex:
        rep = robustness_report(args.spec, args.controllers, kind, amount, args.samples, args.seed, digits=digits,
                                executor=ex)
    if args.json:
        print(dumps(rep))
    else:
        w = rep["worst_member"]
        print(f"{rep['spec']} on {rep['samples']} members of {rep['name']} (seed {rep['seed']}, {ex.describe()}): "
              f"{rep['passed_members']} meet every requirement ({rep['fraction']:.1%}; {rep['confidence']:.0%} lower bound "
              f"{rep['fraction_lower_bound']:.1%})")
        print(f"  worst member {w['member']} (DC gain {w['dc_gain']:.4g}): "
              + ("; ".join(w["failures"]) if w["failures"] else f"passes, relative slack {w['worst_relative_slack']:.3g}"))
        for line in breakdown_lines(rep["breakdown"], rep["members"]):
            print(f"  {line}")
        if rep.get("gain_interval"):
            print(f"  {gain_interval_line(rep['gain_interval'])}")
    return 0 if rep["passed"] else 1


def gain_interval_line(g: dict) -> str:
    """What a gain set's report proves (see synth.verify.montecarlo.gain_set_proof), as one line of text."""
    if g.get("low") is None:
        return f"gain interval: {g['statement']}"
    ends = ", ".join(f"{side} end at {g[side + '_hz']:.4g} Hz" for side in ("low", "high")
                     if g.get(side + "_hz") is not None)
    lo, hi = g["set_range"]
    return (f"stable for every plant-gain factor in ({_fmt(g['low'])}, {_fmt(g['high'])})"
            f"{f' (phase crossovers: {ends})' if ends else ''}; the set's range [{lo:g}, {hi:g}] is "
            f"{'inside it: proven stable' if g['set_range_proven_stable'] else 'NOT inside it'}")


def breakdown_lines(b: dict, members: list | None = None) -> list:
    """The failure breakdown of a Monte-Carlo report as lines of text (see synth.verify.montecarlo).

    With the report's ``members``, the line of unreachable members says how many of them pass all the same (the
    pass fraction counts every member) and the per-requirement lines say how many members they are drawn from.
    """
    out = []
    u = b["unreachable"]
    if u["members"]:
        names = ", ".join(u["names"][:3]) + (f" and {u['members'] - 3} more" if u["members"] > 3 else "")
        counted = ""
        if members is not None:
            apart = set(u["names"])
            passing = sum(1 for m in members if m["member"] in apart and m["passed"])
            counted = f"; {passing} of them pass all the same, and the pass fraction counts all of them"
        out.append(f"{u['members']} member(s) cannot reach a reference level at all (physics, not the controller"
                   f"{counted}): {names}")
        if members is not None and b["by_requirement"]:
            rest = sum(1 for m in members if not m["passed"] and m["member"] not in apart)
            out.append(f"of the other {rest} failing member(s), per requirement:")
    for r in b["by_requirement"]:
        rel = "<=" if r["kind"] == "max" else ">="
        out.append(f"{r['members']} fail {r['requirement']}: worst {_fmt(r['worst_value'])} {r['unit']} "
                   f"({r['worst_member']}, {r['where']}), limit {rel} {r['limit']:g} {r['unit']}")
    return out


def cmd_tradeoff(args) -> int:
    """``synth tradeoff``: one requirement or uncertainty amount swept, each point solved and verified."""
    _resolve_executor(args)
    from .executor import open_executor
    from .spec.load import load_problem
    from .tradeoff import tradeoff, write_tradeoff, VARIABLE_AMOUNTS
    problem = load_problem(args.spec)
    with open_executor(args.jobs, args.dask, args.dask_timeout_s, preload=("synth.pipeline",)) as ex:
        pts = tradeoff(args.spec, args.vary, args.lo, args.hi, args.points, ex if ex.kind != "serial" else None)
    unit = "%" if args.vary in VARIABLE_AMOUNTS else _req_unit(args.vary, problem)
    csv, png = write_tradeoff(pts, args.spec, args.vary, args.out, unit, problem.objective)
    if args.json:
        print(dumps([p.__dict__ for p in pts]))
    else:
        print(f"{args.spec}: {problem.objective} against {args.vary} ({unit or 'no unit'}), {len(pts)} points")
        for p in pts:
            y = "-" if p.yield_lower_bound is None else f"{100 * p.yield_lower_bound:.1f} %"
            print(f"  {args.vary} {p.value:<10.4g} {p.verdict:22s} objective {_fmt(p.objective):>8s}  "
                  f"yield lower bound {y}  binding {p.binding or '-'}")
        print(f"  wrote {csv} and {png}")
    return 0


def _req_unit(field: str, problem) -> str:
    from .requirements import REQUIREMENTS
    u = next(r.unit for r in REQUIREMENTS if r.field == field)
    return u.replace("output", problem.plant.output_unit)  # "output", "V/output" (noise gain)


def cmd_sequence(args) -> int:
    from .gripper import run_sequence
    worst = 0
    rows = []
    for f in args.files:
        try:
            res = run_sequence(f, args.out, args.controllers, log=lambda s: print(s, file=sys.stderr))
        except InputError as exc:
            print(f"error: {exc}", file=sys.stderr)
            worst = 2
            continue
        print(f"{f}: {'PASS' if res.passed else 'FAIL'}  ({len(res.certificate['fingers'])} fingers, "
              f"{res.certificate['duration_s']:g} s)")
        for fr in res.certificate["fingers"]:
            m = fr["metrics"]
            jumps = max((s["voltage_jump_V"] for s in m["switches"]), default=0.0)
            u_abs = max(abs(m['u_max_V']), abs(m['u_min_V']))
            if res.certificate.get("kind") == "position-sequence":  # no contact, no switches: the steps and the hold
                print(f"  {fr['name']}: grasp settling {_fmt(m['grasp']['settling_time_s'])} s, hold error "
                      f"{_fmt(m.get('hold_error_max'))} {fr['position_unit']}, holding {_fmt(m.get('u_hold_V'))} V, release settling "
                      f"{_fmt(m['release']['settling_time_s'])} s, |u| <= {u_abs:.3g} V")
                continue
            print(f"  {fr['name']} (position {fr.get('position_family', '-')}, force {fr.get('force_family', '-')}): "
                  f"contact at {_fmt(m['contact_time_s'])} s, touch settling "
                  f"{_fmt(m.get('touch', {}).get('settling_time_s'))} s, grasp settling "
                  f"{_fmt(m['grasp']['settling_time_s'])} s, release settling {_fmt(m['release']['settling_time_s'])} s,"
                  f" largest switch jump {jumps:.3g} V, |u| <= {u_abs:.3g} V")
        for m in res.messages:
            print(f"  not met: {m}")
        print(f"  wrote {res.out_dir}/sequence.json")
        rows.append(res.certificate)
        if not res.passed:
            worst = max(worst, 1)
    if args.json:
        print(dumps(rows))
    return worst


def cmd_verify(args) -> int:
    from .api import verify_spec
    from .certificate import trajectories_of
    from .report.files import csv_text, staged_directory, write_text_atomic
    worst = 0
    results = []
    for spec in args.specs:
        try:
            res = verify_spec(spec, args.controllers, "recorded" if args.recorded_members else "simulated")
        except InputError as exc:
            print(f"error: {exc}", file=sys.stderr)
            worst = 2
            results.append((spec, str(exc)))
            continue
        results.append((spec, res))
        print(f"{spec}: {'OK' if res.ok else 'FAILED'}")
        for m in res.messages:
            print(f"  {m}")
        if res.check is not None and res.check.members == "recorded":
            print("  uncertainty members: their recorded summaries checked (drawn again, counts and bounds derived "
                  "again), not simulated again")
        ver = res.check.verification if res.check is not None else None
        if args.out and ver is not None:
            out = Path(args.out) / Path(spec).stem
            with staged_directory(out) as tmp:
                for s, tr in zip(ver.scenarios, trajectories_of(ver)):
                    write_text_atomic(tmp / f"{s.name}.csv", csv_text(tr))
            print(f"  wrote the re-simulated scenarios to {out}/")
        if not res.ok:
            worst = max(worst, 1)
    if args.junit:
        from .report.junit import write_verify_junit
        write_verify_junit(args.junit, results)
    return worst


def cmd_export(args) -> int:
    """``synth export``: C code of committed, re-verified controllers (PID, LQR, MPC); ``--replay`` checks it against
    the lock."""
    from .export.c import export_c, replay_exported
    scalar = "float" if args.float else "double"
    worst = 0
    for src, out in export_c(args.specs, args.out, args.controllers, scalar):
        print(f"{src.spec}: wrote {out}/ ({src.stem}.h, {src.stem}.c, Makefile, replay.c; {src.family}, "
              f"{src.law.n} states, {scalar}; certificate {src.lock} re-verified)")
        if not args.replay:
            continue
        rep = replay_exported(src, out)
        for r in rep["scenarios"]:
            ns = r["step_ns"]
            print(f"  replay {r['name']}: max |du| {r['max_abs_du_V']:.3g} V over {r['rows']} steps; step "
                  f"{ns['median']:.1f} ns median, {ns['p99']:.1f} ns p99, {ns['max']:.1f} ns max")
            if "qp" in r:
                q, cf = r["qp"], r["closed_form"]
                print(f"    closed form {cf['rows']} samples, max |du| {cf['max_abs_du_V']:.3g} V (limit "
                      f"{cf['tolerance_V']:g} V); QP {q['rows']} samples, max |du| {q['max_abs_du_V']:.3g} V (limit 2 x "
                      f"bound + {cf['tolerance_V']:g} V, at most {q['tolerance_max_V']:.3g} V), {q['iterations_max']} "
                      f"iterations at most, {q['fallback_rows']} fallbacks; QP step {q['step_ns']['median']:.0f} ns "
                      f"median, {q['step_ns']['max']:.0f} ns max")
                if not r.get("counts_agree", True):
                    print(f"    QP counts {r['c_counts']} differ from the lock's {r['lock_counts']}")
        if not rep["passed"]:
            if src.family == "mpc":
                print(f"  replay FAILED: {sum(r.get('outside', 0) for r in rep['scenarios'])} samples outside their "
                      f"tolerance ({scalar})")
            else:
                print(f"  replay FAILED: max |du| {rep['max_abs_du_V']:.3g} V exceeds {rep['tolerance_V']:g} V "
                      f"({scalar})")
            worst = 1
    return worst


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="synth", description="Declarative controller synthesis with exact closed-loop verification.")
    p.add_argument("--debug", action="store_true", help="show Python tracebacks")
    sub = p.add_subparsers(dest="command", parser_class=_Parser, required=True)
    a = sub.add_parser("plants", help="list the plant library, or show one plant")
    a.add_argument("name", nargs="?")
    a.add_argument("--json", action="store_true")
    a.set_defaults(fn=cmd_plants)
    a = sub.add_parser("analyze", help="analyse the unity-feedback loop of a plant and a controller C(z) = num/den")
    a.add_argument("plant")
    a.add_argument("--num", help='controller numerator, descending powers of z, e.g. "0.66 0.02 -0.59"')
    a.add_argument("--den", help='controller denominator, e.g. "1 0 -1"')
    a.add_argument("--band", type=float, default=5.0, help="settling band, %% (default 5)")
    a.add_argument("--json", action="store_true")
    a.set_defaults(fn=cmd_analyze)
    a = sub.add_parser("compile", help="design, verify and certify controllers from specs")
    a.add_argument("specs", nargs="+")
    a.add_argument("--out", default="build")
    a.add_argument("--controllers", default="controllers", help="directory of the lock certificates")
    a.add_argument("--no-lock", action="store_true", help="do not write the lock certificate")
    a.add_argument("--relock", action="store_true",
                   help="write the fresh design's lock even when the committed one still holds")
    a.add_argument("--resolve", action="store_true",
                   help="design afresh even when the committed lock is up to date, and compare (engine regressions)")
    a.add_argument("--json", action="store_true", help="print the summary as JSON")
    a.add_argument("--jobs", "-j", type=int, default=None,
                   help="compile specs in parallel on this many local processes (default: [tool.synth] jobs, else 1)")
    a.add_argument("--dask", metavar="ADDRESS", help="run the solves on the Dask scheduler at ADDRESS "
                   "(default: [tool.synth] dask in ./pyproject.toml)")
    a.add_argument("--junit", help="write JUnit XML (one test case per spec and requirement) to this file")
    a.add_argument("--no-report", action="store_true", help="skip plots and HTML/Markdown reports")
    a.add_argument("--no-physical-limit", action="store_true",
                   help="skip the LP lower bound on settling time (reported only; never part of the verdict)")
    a.set_defaults(fn=cmd_compile)
    a = sub.add_parser("report", help="regenerate plots and reports of compiled specs from their certificates")
    a.add_argument("dirs", nargs="+", help="build/<spec> directories")
    a.add_argument("--controllers", default="controllers",
                   help="directory of the lock certificates whose designs the index ranks (default controllers)")
    a.set_defaults(fn=cmd_report)
    a = sub.add_parser("rank", help="count the yield under plant gain +/-20 %% of every committed design (only the "
                                     "missing or stale ones) and name each plant's design for the rig")
    a.add_argument("--controllers", default="controllers", help="directory of the lock certificates")
    a.add_argument("--jobs", "-j", type=int, default=None, help="local processes (default: [tool.synth] jobs, else 1)")
    a.add_argument("--dask", metavar="ADDRESS", help="run the Monte-Carlo chunks on the Dask scheduler at ADDRESS")
    a.set_defaults(fn=cmd_rank)
    a = sub.add_parser("tradeoff", help="re-solve a spec along one requirement or uncertainty amount: the price "
                                         "of robustness as a curve (CSV and plot)")
    a.add_argument("spec")
    a.add_argument("--vary", required=True, help="a requirement field (e.g. peak_sensitivity_max) or an "
                                                 "uncertainty amount (gain, pole_radius, time_constant)")
    a.add_argument("--from", dest="lo", type=float, required=True, help="first value, in the requirement's unit")
    a.add_argument("--to", dest="hi", type=float, required=True, help="last value")
    a.add_argument("--points", type=int, default=5, help="number of values, at least 2 (default 5)")
    a.add_argument("--out", default="build/tradeoff", help="writes OUT/<spec>-<NAME>.csv and .png")
    a.add_argument("--jobs", type=int, default=None, help="local processes (default: [tool.synth] jobs, else 1)")
    a.add_argument("--dask", default=None, help="Dask scheduler address")
    a.add_argument("--json", action="store_true")
    a.set_defaults(fn=cmd_tradeoff)
    a = sub.add_parser("verify", help="re-check checked-in certificates against the current specs and plants")
    a.add_argument("specs", nargs="+")
    a.add_argument("--controllers", default=None,
                   help="directory of the lock certificates (default: controllers/ of each spec's project root)")
    a.add_argument("--junit", help="write JUnit XML: one test suite per spec, one test case per requirement")
    a.add_argument("--out", help="also write each re-simulated scenario as OUT/<spec>/<scenario>.csv (t,r,y,u,u_cmd)")
    a.add_argument("--recorded-members", action="store_true",
                   help="check the uncertainty sets' recorded member summaries (drawn again from the seed, the pass "
                        "counts, bounds and worst members derived again) instead of simulating every member again; "
                        "the design and its design members are verified again either way")
    a.set_defaults(fn=cmd_verify)
    a = sub.add_parser("export", help="write the committed, re-verified controller of each spec as C (PID, LQR, MPC)")
    a.add_argument("specs", nargs="+")
    a.add_argument("--lang", default="c", choices=["c"], help="target language (default c)")
    a.add_argument("--out", default="build/export", help="writes OUT/<stem>/ per spec (default build/export)")
    a.add_argument("--controllers", default="controllers", help="directory of the lock certificates")
    a.add_argument("--float", action="store_true", help="float API, state and arithmetic (default double)")
    a.add_argument("--replay", action="store_true",
                   help="build the library and replay every re-simulated scenario through it (needs make and cc); "
                        "exit 1 when |du| exceeds 1e-9 V (double) or 1e-4 V (float) (an MPC's QP samples: twice the "
                        "QP's error bound plus that)")
    a.set_defaults(fn=cmd_export)
    a = sub.add_parser("robust", help="Monte-Carlo verification of a committed controller over plant perturbations")
    a.add_argument("spec")
    a.add_argument("--perturb", default="gain:10",
                   help="gain:PCT, pole_radius:PCT, time_constant:PCT, rounding:DIGITS or interval (default gain:10)")
    a.add_argument("--samples", type=int, default=200)
    a.add_argument("--seed", type=int, default=0)
    a.add_argument("--jobs", "-j", type=int, default=None,
                   help="verify member chunks on this many local processes (default: [tool.synth] jobs; else, for a "
                        "controller run sample by sample (MPC), one per 10 members up to one per core; else 1)")
    a.add_argument("--dask", metavar="ADDRESS", help="verify member chunks on the Dask scheduler at ADDRESS")
    a.add_argument("--controllers", default="controllers")
    a.add_argument("--json", action="store_true")
    a.set_defaults(fn=cmd_robust)
    a = sub.add_parser("sequence", help="run and verify a gripper sequence of committed finger controllers")
    a.add_argument("files", nargs="+")
    a.add_argument("--out", default="build")
    a.add_argument("--controllers", default="controllers")
    a.add_argument("--json", action="store_true")
    a.set_defaults(fn=cmd_sequence)
    a = sub.add_parser("explain", help="show what a spec compiles into: variables, objective, every term and check, "
                       "each with its spec line")
    a.add_argument("spec")
    a.add_argument("--json", action="store_true")
    a.set_defaults(fn=cmd_explain)
    a = sub.add_parser("schema", help="print the JSON Schema of spec files (or plant files, or certificates)")
    a.add_argument("--plant", action="store_true", help="the schema of plant files")
    a.add_argument("--certificate", action="store_true", help="the schema of certificates (controller.json)")
    a.set_defaults(fn=cmd_schema)
    return p


def _on_term(signum, frame):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    """Entry point of the ``synth`` console script."""
    argv = sys.argv[1:] if argv is None else argv
    debug = "--debug" in argv
    signal.signal(signal.SIGTERM, _on_term)
    try:
        args = build_parser().parse_args(argv)
        return int(args.fn(args) or 0)
    except SynthError as exc:
        if debug:
            raise
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("interrupted: no output was left half-written", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
