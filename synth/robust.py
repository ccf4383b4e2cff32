"""Monte-Carlo robustness of a committed controller over perturbations of its plant model.

``synth robust`` asks the question after the fact: the controller in ``controllers/`` is
rebuilt from its certificate and verified, with the exact checks, on seeded perturbed
copies of the spec's nominal plant (:mod:`synth.plant.uncertainty`). The verification
itself is :mod:`synth.verify.montecarlo`, the same one a spec's ``uncertainty:`` block uses.
"""
from __future__ import annotations

from pathlib import Path

from .certificate import read_certificate
from .errors import InputError
from .plant.uncertainty import perturbed_plants
from .spec.load import load_problem
from .spec.schema import UncertaintySet
from .verify.montecarlo import clopper_pearson_lower, uncertainty_report, verify_members

__all__ = ["perturbed_plants", "robustness_report", "clopper_pearson_lower", "parse_perturbation", "default_jobs"]


def parse_perturbation(text: str) -> tuple[str, float | None, int | None]:
    """``gain:20`` -> ("gain", 0.2, None); ``rounding:4`` -> ("rounding", None, 4); ``interval``."""
    kind, _, arg = text.partition(":")
    try:
        if kind in ("gain", "pole_radius", "time_constant"):
            amount = float(arg.rstrip("%")) / 100
            if not 0 < amount < 1:
                raise ValueError
            return kind, amount, None
        if kind == "rounding":
            return kind, None, int(arg)
        if kind == "interval" and not arg:
            return kind, None, None
    except ValueError:
        pass
    raise InputError(f"--perturb: expected gain:PCT, pole_radius:PCT, time_constant:PCT, rounding:DIGITS or interval, found {text!r}")


MEMBERS_PER_JOB = 10  # members of a sample-by-sample law that repay starting one more worker process


def default_jobs(spec: str | Path, controllers_dir: str | Path = "controllers", n: int = 2) -> int:
    """Local processes ``synth robust`` uses when neither ``--jobs`` nor ``[tool.synth] jobs`` says.

    For a controller run sample by sample (a family that rebuilds its law from the certificate: the
    MPC, whose members each run QPs and cost up to seconds) one process per :data:`MEMBERS_PER_JOB`
    members, up to one per core: a worker costs seconds to start (its imports), which fewer members
    would not repay. 1 for a linear controller (every member in one batch evaluation, faster than
    starting a pool) and when the certificate cannot be read (the report then says why).
    """
    import os

    from .families import REGISTRY
    try:
        entry = read_certificate(Path(controllers_dir) / f"{Path(spec).stem}.json")["controller"]
        fam = REGISTRY.get(entry["type"])
    except (InputError, KeyError, TypeError):  # no or a broken lock: robustness_report says why, located
        return 1
    if getattr(fam, "rebuild", None) is None:
        return 1
    return max(1, min(os.cpu_count() or 1, int(n) // MEMBERS_PER_JOB))


def robustness_report(spec: str | Path, controllers_dir: str | Path = "controllers", kind: str = "gain",
                      amount: float | None = 0.1, n: int = 200, seed: int = 0, confidence: float = 0.95,
                      digits: int | None = None, executor=None) -> dict:
    """Verify the committed controller of ``spec`` on ``n`` perturbed plants.

    Parameters
    ----------
    spec : path
        The spec whose lock certificate ``controllers_dir/<stem>.json`` holds the controller.
    kind, amount, digits
        The perturbation (see :func:`synth.plant.uncertainty.perturbed_plants`); amount as a fraction.
    n, seed, confidence
        Members, generator seed, confidence level of the lower bound.
    executor : synth.executor.Executor, optional
        Where the member chunks run (default: this process).

    Returns
    -------
    dict
        As :func:`synth.verify.montecarlo.uncertainty_report` (members passing, fraction, Clopper-Pearson
        lower bound, worst member, every member's summary), with ``passed`` true iff every member passes.
    """
    if n < 1 or n > 100_000:
        raise InputError("--samples must be between 1 and 100000")
    spec = Path(spec)
    lock = Path(controllers_dir) / f"{spec.stem}.json"
    if not lock.is_file():
        raise InputError(f"no certificate {lock}: compile the spec first")
    cert = read_certificate(lock)
    problem = load_problem(spec)
    base = problem.plant
    if kind == "interval" and base.interval is None:
        from .plant.library import load_plant
        base = load_plant("ipmc-interval")
    cfg = UncertaintySet(perturb=kind, amount=None if amount is None else f"{amount * 100:.17g} %", digits=digits,
                         samples=n, seed=seed, confidence=f"{confidence * 100:.17g} %")
    members = perturbed_plants(base, kind, n, seed, amount=amount, digits=digits)
    summaries = verify_members(problem, {"controller": cert["controller"], "method": cert.get("method", "")},
                               members, executor)
    rep = uncertainty_report(cfg.label, base.name, cfg, summaries)
    if kind == "gain":
        from .families import design_from_entry
        from .verify.montecarlo import gain_set_proof
        design = design_from_entry(cert["controller"], problem, cert.get("method", ""))
        rep["gain_interval"] = gain_set_proof(base, design, amount)
    # no pass-fraction requirement here: the verdict of a robustness check is "every member passes"
    rep.update({"spec": str(spec), "passed": rep["passed_members"] == rep["samples"]})
    return rep
