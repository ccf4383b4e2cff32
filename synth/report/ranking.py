"""The ranking of a plant's committed designs: the numbers that decide which one goes on the rig, and the rule.

Rows come from the lock certificates (``controllers/<spec>.json``), grouped by the plant a
certificate names. One number a lock does not hold is the yield under plant-gain uncertainty:
the fraction of perturbed plants (gain +/-20 %) on which the design meets every requirement,
with its one-sided 95 % Clopper-Pearson lower bound. A spec whose own uncertainty sets include
a gain +/-20 % set has that set's count in its lock; every other design is verified on 100
members of gain +/-20 %, seed 0 (the members of ``synth robust SPEC --perturb gain:20
--samples 100 --seed 0``).

That Monte-Carlo takes seconds for a PID or an LQR and minutes for an MPC, so its counts are
kept in ``controllers/ranking/gain-20pct.json``: one entry per lock, valid while the lock's
sha256 and the set definition are those the entry records. ``synth rank`` starts the file and
counts every missing or stale entry; from then on every compile (and ``synth report``) reuses
each valid entry and counts only the designs whose entry is missing or stale. A controllers
directory without the file gets its tables without yields (a first compile, or a scratch
directory, does not pay minutes of Monte-Carlo it did not ask for). An unchanged set of locks
gives a byte-identical file (entries sorted by spec, numbers as every certificate writes them).

The rule (:func:`rank`): a passing verdict first, then the larger yield lower bound, then the
shorter worst settling time. A design shared by several plants (``plants`` lists more than one
named plant) is left out: its requirements hold over all its plants at once, while the yield
perturbs one nominal plant, so its row would not compare like with like.
"""
from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

from ..errors import InputError
from ..jsonio import dumps, number
from .files import write_text_atomic

__all__ = ["YIELD_FILE", "GAIN_SET", "CONFIDENCE", "RULE", "left_out_reason", "yield_set", "lock_sha256",
           "read_yields", "valid_yields", "stale_yields", "update_yields", "design_row", "rank", "choice_line", "plant_groups"]

YIELD_FILE = Path("ranking") / "gain-20pct.json"  # under the controllers directory, beside (not among) the locks
GAIN_SET = {"perturb": "gain", "amount": 0.2, "samples": 100, "seed": 0}
CONFIDENCE = 0.95
RULE = ("verdict pass first, then the larger 95 % lower bound of the yield under plant gain +/-20 %, "
        "then the shorter worst settling time")
_DEFINITION = ("yield of each committed design under plant gain +/-20 %: members meeting every requirement of the "
               "spec, of the spec's own gain +/-20 % set when it has one (counted in its lock), else of 100 members, "
               "seed 0; lower_bound: one-sided 95 % Clopper-Pearson lower bound; an entry holds while lock_sha256 "
               "is the sha256 of the lock file and set is the set the lock gets")


def left_out_reason(cert: dict) -> str | None:
    """Why a lock is not ranked with its plant's designs (None: it is ranked)."""
    named = [p.get("name") for p in cert.get("plants", []) if p.get("role") in ("nominal", "named")]
    if len(named) > 1:
        return (f"one design for {len(named)} plants ({', '.join(named)}): its requirements hold over all of them at "
                "once, while the yield perturbs one nominal plant, so it is not ranked against single-plant designs")
    if "controller" not in cert:
        return "no controller"
    return None


def _own_gain_set(cert: dict) -> dict | None:
    for u in cert.get("verification", {}).get("uncertainty") or []:
        if u.get("perturb") == "gain" and u.get("amount_pct") is not None and \
                math.isclose(float(u["amount_pct"]), 100 * GAIN_SET["amount"]):
            return u
    return None


def yield_set(cert: dict) -> dict:
    """The set a lock's yield is counted on: its spec's own gain +/-20 % set, else :data:`GAIN_SET`."""
    u = _own_gain_set(cert)
    if u is None:
        return dict(GAIN_SET)
    return {"own": u["name"], "perturb": "gain", "amount": GAIN_SET["amount"], "samples": int(u["samples"]),
            "seed": int(u["seed"])}


def lock_sha256(path: str | Path) -> str:
    """sha256 of a lock file's bytes (hex)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def read_yields(controllers_dir: str | Path) -> dict:
    """The yield file of ``controllers_dir`` (an empty one when absent or unreadable)."""
    f = Path(controllers_dir) / YIELD_FILE
    try:
        data = json.loads(f.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        data = None
    if not isinstance(data, dict) or not isinstance(data.get("entries"), dict):
        data = {"entries": {}}
    return data


def _locks(controllers_dir: Path) -> dict:
    """Every readable lock of ``controllers_dir`` that is ranked: stem -> (path, certificate)."""
    out = {}
    for f in sorted(Path(controllers_dir).glob("*.json")):
        try:
            c = json.loads(f.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            continue
        if isinstance(c, dict) and "verification" in c and left_out_reason(c) is None:
            out[f.stem] = (f, c)
    return out


def _valid(entry, path: Path, cert: dict) -> bool:
    return isinstance(entry, dict) and entry.get("lock_sha256") == lock_sha256(path) and \
        entry.get("set") == yield_set(cert) and isinstance(entry.get("passed_members"), int)


def valid_yields(controllers_dir: str | Path) -> dict:
    """stem -> entry of the yield file, for the ranked locks whose entry holds (their sha256 and set match)."""
    entries = read_yields(controllers_dir)["entries"]
    return {s: entries[s] for s, (f, c) in _locks(Path(controllers_dir)).items() if _valid(entries.get(s), f, c)}


def stale_yields(controllers_dir: str | Path, stems=None) -> list:
    """Stems of the ranked locks (all, or those in ``stems``) whose yield entry is missing or stale."""
    entries = read_yields(controllers_dir)["entries"]
    locks = _locks(Path(controllers_dir))
    return [s for s, (f, c) in locks.items() if (stems is None or s in stems) and not _valid(entries.get(s), f, c)]


def _entry(sha: str, ys: dict, k: int, n: int) -> dict:
    from ..verify.montecarlo import clopper_pearson_lower
    return {"lock_sha256": sha, "set": ys, "passed_members": int(k), "samples": int(n),
            "lower_bound": clopper_pearson_lower(int(k), int(n), CONFIDENCE)}


def _spec_path(cert: dict, controllers_dir: Path, specs: dict, stem: str) -> Path:
    if stem in specs:
        return Path(specs[stem])
    rel = Path(cert.get("spec", f"specs/{stem}.yaml"))
    for cand in (rel, controllers_dir.resolve().parent / rel):
        if cand.is_file():
            return cand
    raise InputError(f"{controllers_dir / (stem + '.json')}: its spec {rel} is not found, so its yield cannot be counted")


def update_yields(controllers_dir: str | Path, stems=None, executor=None, specs: dict | None = None,
                  log=lambda s: None) -> tuple[dict, list]:
    """Bring the yield file of ``controllers_dir`` up to date and write it (atomically) when it changed.

    Parameters
    ----------
    controllers_dir : path
        The directory of the lock certificates; the file is ``controllers_dir/ranking/gain-20pct.json``.
    stems : collection of str, optional
        Count the yields of these locks only when missing or stale (default: every ranked lock). Valid
        entries of other locks are kept; entries of locks no longer present are dropped.
    executor : synth.executor.Executor, optional
        Where the Monte-Carlo chunks run (default: this process).
    specs : dict, optional
        stem -> spec path, for specs not at the path their lock records.
    log : callable
        Receives one line per counted yield.

    Returns
    -------
    (dict, list)
        The file's content and the stems whose yield was counted now.
    """
    from ..plant.uncertainty import perturbed_plants
    from ..spec.load import load_problem
    from ..verify.montecarlo import verify_member_sets
    d = Path(controllers_dir)
    specs = specs or {}
    old = read_yields(d)
    locks = _locks(d)
    entries = {s: e for s, e in old["entries"].items() if s in locks}
    todo = stale_yields(d, stems)
    jobs, owners, counted = [], [], []
    for s in todo:
        f, c = locks[s]
        ys = yield_set(c)
        if "own" in ys:  # counted by the compile that wrote the lock: no member to verify again
            u = _own_gain_set(c)
            entries[s] = _entry(lock_sha256(f), ys, u["passed_members"], u["samples"])
            counted.append(s)
            continue
        try:
            problem = load_problem(_spec_path(c, d, specs, s))
        except InputError as exc:  # the index still gets written: this design's yield shows as not counted
            log(f"{s}: yield not counted: {exc}")
            continue
        members = perturbed_plants(problem.plant, "gain", ys["samples"], ys["seed"], amount=ys["amount"])
        jobs.append((problem, {"controller": c["controller"], "method": c.get("method", "")}, members))
        owners.append(s)
    # the slow ones first (an MPC's members are simulated one by one), so a pool is not left waiting on one of them
    order = sorted(range(len(jobs)), key=lambda i: locks[owners[i]][1]["controller"].get("type") != "mpc")
    results = verify_member_sets([jobs[i] for i in order], executor)
    for i, members in zip(order, results):
        s = owners[i]
        k = sum(bool(m["passed"]) for m in members)
        entries[s] = _entry(lock_sha256(locks[s][0]), yield_set(locks[s][1]), k, len(members))
        counted.append(s)
        log(f"{s}: yield {k}/{len(members)} under gain +/-20 % (lower bound {entries[s]['lower_bound']:.3f})")
    data = {"definition": _DEFINITION, "default_set": dict(GAIN_SET), "confidence": CONFIDENCE,
            "entries": {s: entries[s] for s in sorted(entries)}}
    f = d / YIELD_FILE
    text = dumps(data) + "\n"
    if not f.is_file() or f.read_text(encoding="utf-8") != text:
        f.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(f, text)
    return data, sorted(counted)


def _steps(cert: dict):
    for sc in cert["verification"]["scenarios"]:
        yield from sc["metrics"].get("steps", [])


def _worst(vals):
    vals = [number(v) for v in vals if v is not None]
    return max(vals) if vals else None


def design_row(stem: str, cert: dict, entry: dict | None = None, u_rms: float | None = None,
               compile_s: float | None = None) -> dict:
    """One design's row of its plant's table, from its lock certificate.

    Parameters
    ----------
    stem : str
        The spec's name.
    cert : dict
        Its lock certificate.
    entry : dict, optional
        Its entry of the yield file (None: no yield).
    u_rms : float, optional
        The largest rms applied voltage over its scenarios, V (from the build's CSVs; None: not available).
    compile_s : float, optional
        Wall time of its solve in this compile, s (None: not compiled in this run).

    Returns
    -------
    dict
        ``settling_s`` (worst settling, s), ``overshoot_pct``, ``undershoot_pct`` (worst over every step, %),
        ``pm_deg`` (smallest phase margin, deg), ``ms`` (peak sensitivity), ``disk_alpha`` (balanced disk margin),
        ``u_peak_V``, ``u_rms_V`` (largest peak and rms applied voltage over the spec's own scenarios, not the
        amplitude checks derived from them, V), ``yield_k``, ``yield_n``, ``yield_lb`` (fraction), ``multiple`` (worst
        settling over the shortest any input within the limits achieves), ``compile_s`` (s), and the verdict.
    """
    s = cert["verification"]["summary"]
    fr = cert["verification"]["frequency"]
    row = {"name": stem, "family": cert["controller"]["type"], "verdict": cert.get("verdict"),
           "passed": cert.get("verdict") == "pass",
           "settling_s": None if s.get("settling_time_s_worst") is None else number(s["settling_time_s_worst"]),
           "overshoot_pct": None if s.get("overshoot_pct_worst") is None else number(s["overshoot_pct_worst"]),
           "undershoot_pct": _worst(st.get("undershoot_pct") for st in _steps(cert)),
           "pm_deg": None if s.get("phase_margin_deg_worst") is None else number(s["phase_margin_deg_worst"]),
           "ms": fr.get("peak_sensitivity"), "disk_alpha": fr.get("disk_margin_alpha"),
           "u_peak_V": _worst(max(abs(number(sc["metrics"]["u_max_V"])), abs(number(sc["metrics"]["u_min_V"])))
                              for sc in cert["verification"]["scenarios"] if "amplitude" not in sc["metrics"]),
           "u_rms_V": u_rms,
           "yield_k": None, "yield_n": None, "yield_lb": None, "yield_set": None,
           "multiple": None if s.get("settling_multiple_worst") is None else number(s["settling_multiple_worst"]),
           "compile_s": compile_s}
    if entry is not None:
        row.update(yield_k=entry["passed_members"], yield_n=entry["samples"], yield_lb=entry["lower_bound"],
                   yield_set=entry["set"].get("own"))
    return row


def _rank_key(row: dict):
    lb = row.get("yield_lb")
    ts = row.get("settling_s")
    ts = math.inf if ts is None or math.isnan(ts) else ts
    return (not row["passed"], -(lb if lb is not None else -1.0), ts, row["name"])


def rank(rows: list) -> list:
    """``rows`` in the order of the rule :data:`RULE` (a passing verdict first, then the larger yield lower bound,
    then the shorter worst settling; a missing yield ranks below any counted one; the name breaks exact ties)."""
    return sorted(rows, key=_rank_key)


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def _s(x) -> str:
    return "-" if x is None else ("never settles" if math.isinf(x) else f"{x:.3g} s")


def choice_line(plant: str, ranked: list) -> str:
    """One sentence naming the design to put on the rig of ``plant`` and why, by :data:`RULE`.

    ``ranked``: the plant's rows as :func:`rank` orders them. The sentence gives the step of the rule that
    decided: the verdict, the yield lower bound against the runner-up's, or (on a tie) the worst settling.
    """
    if not ranked:
        return f"{plant}: no committed design."
    best = ranked[0]
    peers = [r for r in ranked[1:] if r["passed"] == best["passed"]]
    npass = sum(r["passed"] for r in ranked)
    ylb = "no yield counted" if best["yield_lb"] is None else \
        f"yield lower bound {_pct(best['yield_lb'])} ({best['yield_k']}/{best['yield_n']})"
    why = [f"it passes ({npass} of {len(ranked)} designs pass)" if best["passed"] else
           f"no design passes (its verdict: {best['verdict']})"]
    if not peers:
        why += [ylb, f"worst settling {_s(best['settling_s'])}"]
    elif peers[0]["yield_lb"] != best["yield_lb"]:
        nxt = peers[0]
        why += [f"{ylb}, above {_pct(nxt['yield_lb'])} of the next, {nxt['name']}",
                f"worst settling {_s(best['settling_s'])}"]
    else:
        nxt = peers[0]
        why += [f"{ylb}, tied with {nxt['name']}",
                f"it settles sooner: worst settling {_s(best['settling_s'])} against {_s(nxt['settling_s'])}"]
    return f"{plant}: put {best['name']} ({best['family']}) on the rig: " + "; ".join(why) + "."


def plant_groups(certs: dict, entries: dict, u_rms: dict | None = None, compile_s: dict | None = None) -> tuple:
    """The ranked tables: ``certs`` (stem -> lock certificate) grouped by plant.

    Returns
    -------
    (list, list)
        Groups ``{"plant", "rows" (ranked), "choice"}`` sorted by plant, and ``(stem, reason)`` of the locks left out.
    """
    u_rms, compile_s = u_rms or {}, compile_s or {}
    by_plant, left = {}, []
    for stem in sorted(certs):
        c = certs[stem]
        why = left_out_reason(c)
        if why:
            left.append((stem, why))
            continue
        by_plant.setdefault(c["plant"], []).append(
            design_row(stem, c, entries.get(stem), u_rms.get(stem), compile_s.get(stem)))
    groups = []
    for plant in sorted(by_plant):
        ranked = rank(by_plant[plant])
        groups.append({"plant": plant, "rows": ranked, "choice": choice_line(plant, ranked)})
    return groups, left
