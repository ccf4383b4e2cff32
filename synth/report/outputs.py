"""Writing a compiled spec: ``build/<spec>/`` (certificate, CSVs, plots, reports; staged, atomic) and its lock.

A compile that does not end in ``pass`` or ``infeasible_as_expected`` never replaces the
lock certificate, so the last good controller is never lost.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from ..certificate import lock_certificate
from ..jsonio import dumps
from .files import csv_text, staged_directory, write_json_atomic, write_text_atomic

__all__ = ["CompileResult", "write_compiled"]


@dataclass
class CompileResult:
    """Outcome of compiling one spec."""

    spec: str
    passed: bool
    expected_infeasible_ok: bool
    certificate: dict
    messages: list
    out_dir: Path | None = None
    lock: object = None  # the synth.lock.LockDecision this compile took (None: no lock directory)
    lock_written: bool = False
    u_rms_V: dict | None = None  # scenario name -> rms applied voltage, V (for the index; never in a certificate)

    @property
    def ok(self) -> bool:
        return self.passed or self.expected_infeasible_ok


def _write_outputs(out: Path, cert: dict, trajectories: list, plant, report: bool = True, figures=None) -> None:
    from .build import write_report
    with staged_directory(out) as tmp:
        for tr, sd in zip(trajectories, cert["verification"]["scenarios"]):
            write_text_atomic(tmp / sd["csv"], csv_text(tr))
        write_json_atomic(tmp / "controller.json", cert)
        if report:
            write_report(json.loads(dumps(cert)), tmp, plant, trajectories, figures)


def write_compiled(path: str | Path, problem, outcome, out_dir: str | Path = "build",
                   controllers_dir: str | Path | None = "controllers", report: bool = True) -> CompileResult:
    """Write a solved problem's outputs: ``out_dir/<stem>/`` (staged, atomic) and, when it verified, the lock."""
    path = Path(path)
    cert = outcome.certificate
    if controllers_dir is not None:
        cert["other_designs"] = _other_designs(Path(controllers_dir), path.stem, problem.plant.name)
        if getattr(problem.spec, "nominal", None):
            cert["price_of_robustness"] = price_of_robustness(cert, problem.spec.nominal, Path(controllers_dir))
    out = Path(out_dir) / path.stem
    _write_outputs(out, cert, outcome.trajectories, problem.plant, report, outcome.figures)
    res = CompileResult(str(path), cert["passed"], cert["expected_infeasible_ok"], cert, outcome.messages, out,
                        outcome.lock, u_rms_V=_rms(cert, outcome.trajectories))
    kept = outcome.lock is not None and outcome.lock.action == "keep"
    if controllers_dir is not None and res.ok and not kept:  # a kept lock is not touched: byte for byte
        write_json_atomic(Path(controllers_dir) / f"{path.stem}.json", lock_certificate(cert))
        res.lock_written = True
    return res


def price_of_robustness(cert: dict, nominal: str, controllers_dir: Path) -> dict:
    """What this design gives up against the committed nominal design of the same plant (spec ``nominal:``).

    Parameters
    ----------
    cert : dict
        This design's certificate (its ``verification.summary``).
    nominal : str
        The nominal spec's stem; its lock is ``controllers_dir/<nominal>.json``.

    Returns
    -------
    dict
        ``nominal_spec``, both worst settling times (s) and ``settling_time_given_up_s`` (this minus the
        nominal's; negative when the robust design is faster), or ``missing`` when the nominal has no lock.
    """
    lock = controllers_dir / f"{nominal}.json"
    mine = (cert.get("verification") or {}).get("summary", {}).get("settling_time_s_worst")
    try:
        theirs = json.loads(lock.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return {"nominal_spec": nominal, "missing": f"{lock} could not be read"}
    ts = (theirs.get("verification") or {}).get("summary", {}).get("settling_time_s_worst")
    out = {"nominal_spec": theirs.get("spec", nominal), "nominal_passed": theirs.get("passed"),
           "nominal_settling_time_s_worst": ts, "settling_time_s_worst": mine}
    if isinstance(ts, (int, float)) and isinstance(mine, (int, float)):
        out["settling_time_given_up_s"] = mine - ts
    return out


def _rms(cert: dict, trajectories: list) -> dict:
    """rms of the applied voltage of every scenario, V, from the signals in memory (in certificate order)."""
    import numpy as np
    return {sc["name"]: float(np.sqrt(np.mean(np.asarray(tr["u"], float) ** 2)))
            for sc, tr in zip(cert["verification"]["scenarios"], trajectories)}


def _other_designs(controllers_dir: Path, stem: str, plant: str) -> list:
    """Summaries of the committed certificates of other specs on the same plant (e.g. PID beside LQR)."""
    out = []
    for f in sorted(controllers_dir.glob("*.json")):
        if f.stem == stem:
            continue
        try:
            c = json.loads(f.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError, UnicodeDecodeError):
            continue
        if isinstance(c, dict) and c.get("plant") == plant and "verification" in c:
            out.append({"spec": c.get("spec"), "family": c.get("controller", {}).get("type"), "passed": c.get("passed"),
                        **c["verification"].get("summary", {})})
    return out
