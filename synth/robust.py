"""Monte-Carlo robustness of a certified controller over perturbations of its plant model.

Each member is a perturbed copy of the spec's plant; the committed controller is verified
against it with the same exact checks as the nominal design. The report gives the fraction
of members that meet every requirement, a one-sided Clopper-Pearson lower confidence bound
on the true fraction, the seed and the worst member.
"""
from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import control as ct
import numpy as np
from scipy.stats import beta

from .errors import InputError
from .pipeline import design_from_certificate
from .plant.checks import interval_members
from .plant.model import load_plant
from .spec.load import load_problem
from .verify.verifier import verify

__all__ = ["perturbed_plants", "robustness_report", "clopper_pearson_lower"]


def clopper_pearson_lower(k: int, n: int, confidence: float = 0.95) -> float:
    """One-sided lower confidence bound on a success probability from k successes in n trials."""
    if k == 0:
        return 0.0
    return float(beta.ppf(1 - confidence, k, n - k + 1))


def perturbed_plants(plant, kind: str, amount: float, n: int, seed: int) -> list:
    """Members of an uncertainty set around ``plant``.

    kind ``gain``: DC gain scaled by a factor uniform in [1 - amount, 1 + amount] (amount a fraction);
    ``pole_radius``: every pole's radius scaled by a factor uniform in [1 - amount, 1 + amount], clipped
    below 1; ``interval``: members of the ipmc-interval coefficient boxes, discretised (amount unused).
    """
    rng = np.random.default_rng(seed)
    out = []
    if kind == "interval":
        box = load_plant("ipmc-interval")
        num_b, den_b, method = box.interval
        nums, dens = interval_members(num_b, den_b, n, seed)
        for i in range(n):
            G = ct.sample_system(ct.tf(nums[i], dens[i]), plant.Ts, method=method)
            out.append(replace(plant, sys=G, name=f"{plant.name}~interval[{i}]"))
        return out
    for i in range(n):
        f = rng.uniform(1 - amount, 1 + amount)
        if kind == "gain":
            G = ct.tf(plant.num * f, plant.den, plant.Ts)
        elif kind == "pole_radius":
            p = np.asarray(plant.sys.poles(), complex)
            p = np.where(np.abs(p) > 0, p / np.abs(p) * np.minimum(np.abs(p) * f, 0.9999), p)
            den = np.real(np.poly(p))
            dc0 = plant.dc_gain
            G = ct.tf(plant.num, den, plant.Ts)
            G = ct.tf(plant.num * dc0 / float(np.real(ct.dcgain(G))), den, plant.Ts)
        else:
            raise InputError(f"unknown perturbation {kind!r}; expected gain, pole_radius or interval")
        out.append(replace(plant, sys=G, name=f"{plant.name}~{kind}[{i}]x{f:.4f}"))
    return out


def robustness_report(spec: str | Path, controllers_dir: str | Path = "controllers", kind: str = "gain",
                      amount: float = 0.1, n: int = 200, seed: int = 0, confidence: float = 0.95) -> dict:
    """Verify the committed controller of ``spec`` on ``n`` perturbed plants; see the module docstring."""
    if n < 1 or n > 100_000:
        raise InputError("--samples must be between 1 and 100000")
    spec = Path(spec)
    lock = Path(controllers_dir) / f"{spec.stem}.json"
    if not lock.is_file():
        raise InputError(f"no certificate {lock}: compile the spec first")
    cert = json.loads(lock.read_text(encoding="utf-8"))
    problem = load_problem(spec)
    design = design_from_certificate(cert, problem)
    members = []
    for pl in perturbed_plants(problem.plant, kind, amount, n, seed):
        pr = replace(problem, plant=pl)
        v = verify(pr, design)
        fails = v.failures()
        reqs = [r for s in v.scenarios for r in s.requirements if not r.advisory] + list(v.frequency_requirements)
        worst = min(((r.slack / abs(r.limit)) if r.limit else (0.0 if r.passed else -math.inf))
                    if math.isfinite(r.slack) else -math.inf for r in reqs)
        members.append({"member": pl.name, "passed": v.passed, "dc_gain": float(np.real(ct.dcgain(pl.sys))),
                        "worst_relative_slack": worst,
                        "failures": [f"{s}: {r.name} {r.value:.4g} (limit {r.limit:g})" for s, r in fails[:5]]})
    k = sum(m["passed"] for m in members)
    worst = min(members, key=lambda m: (m["passed"], m["worst_relative_slack"]))
    return {"spec": str(spec), "plant": problem.plant.name, "perturbation": kind, "amount": amount,
            "samples": n, "seed": seed, "passed": k, "fraction": k / n, "confidence": confidence,
            "fraction_lower_bound": clopper_pearson_lower(k, n, confidence), "worst_member": worst,
            "members": members}
