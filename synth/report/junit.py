"""JUnit XML of compile results: one test suite per spec, one test case per requirement."""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from .files import write_text_atomic
from .pages import requirements_rows

__all__ = ["junit_xml", "write_junit", "verify_junit_xml", "write_verify_junit"]


def _document(name: str, results: list, fill) -> str:
    """JUnit XML: one test suite per (spec, result); ``fill(suite, spec, result) -> (tests, failures)`` adds a
    result's test cases; a result that is an error message is one ``load`` case in error."""
    root = ET.Element("testsuites", name=name)
    total = [0, 0, 0]
    for spec, res in results:
        suite = ET.SubElement(root, "testsuite", name=str(spec))
        if isinstance(res, str):
            tc = ET.SubElement(suite, "testcase", classname=str(spec), name="load")
            ET.SubElement(tc, "error", message=res).text = res
            counts = (1, 0, 1)
        else:
            counts = (*fill(suite, str(spec), res), 0)
        for k, v in zip(("tests", "failures", "errors"), counts):
            suite.set(k, str(v))
        total = [t + c for t, c in zip(total, counts)]
    for k, v in zip(("tests", "failures", "errors"), total):
        root.set(k, str(v))
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def _compile_cases(suite, spec: str, cert: dict) -> tuple:
    n = f = 0
    expected = set(cert.get("expect_infeasible") or [])
    for r in requirements_rows(cert):
        tc = ET.SubElement(suite, "testcase", classname=spec, name=f"{r['where']}: {r['name']}")
        n += 1
        if not r["passed"] and r.get("excused_by") in expected:
            # only a failure a declared, found proof entails is skipped; every other one fails
            ET.SubElement(tc, "skipped", message=f"entailed by the proof {r['excused_by']} the spec declares")
        elif not r["passed"]:
            f += 1
            msg = f"{r['name']} = {r['value']} {r['unit']}, limit {r['limit']}"
            ET.SubElement(tc, "failure", message=msg, type="requirement").text = r.get("detail", msg)
    for d in cert.get("diagnosis", []):
        tc = ET.SubElement(suite, "testcase", classname=spec, name=f"diagnosis: {d['requirement']}")
        n += 1
        if d["requirement"] not in expected:
            f += 1
            ET.SubElement(tc, "failure", message=d["message"], type="diagnosis")
    missing = expected - {d["requirement"] for d in cert.get("diagnosis", [])}
    for m in sorted(missing):
        tc = ET.SubElement(suite, "testcase", classname=spec, name=f"expected proof: {m}")
        n += 1
        f += 1
        ET.SubElement(tc, "failure", message=f"the spec expects {m} but no proof was found", type="diagnosis")
    return n, f


def junit_xml(results: list) -> str:
    """JUnit XML text for a list of (spec, certificate or error message) pairs."""
    return _document("synth", results, _compile_cases)


def write_junit(path: str | Path, results: list) -> None:
    """Write :func:`junit_xml` atomically."""
    write_text_atomic(path, junit_xml(results))


def _verify_cases(suite, spec: str, res) -> tuple:
    n = f = 0
    ver = res.check.verification if res.check is not None else None
    declared = set((res.certificate.expect_infeasible if res.certificate is not None else None) or [])
    reqs = [] if ver is None else \
        [(s.name, r) for s in ver.scenarios for r in s.requirements] + \
        [(f"loop@{r.plant}" if r.plant else "loop", r) for r in ver.frequency_requirements]
    for where, r in reqs:
        step = f" step {r.step}" if r.step is not None else ""
        tc = ET.SubElement(suite, "testcase", classname=spec, name=f"{where}{step}: {r.name}")
        n += 1
        if not r.passed and r.excused_by in declared:
            ET.SubElement(tc, "skipped", message=f"entailed by the proof {r.excused_by} the spec declares")
        elif not r.passed:
            f += 1
            msg = f"{r.name} = {r.value:.6g} {r.unit}, limit {r.limit:g}"
            ET.SubElement(tc, "failure", message=msg, type="requirement").text = r.detail or msg
    tc = ET.SubElement(suite, "testcase", classname=spec, name="lock")
    n += 1
    if not res.ok:
        f += 1
        msg = "; ".join(res.messages) or "the lock does not hold"
        ET.SubElement(tc, "failure", message=msg, type="lock").text = msg
    return n, f


def verify_junit_xml(results: list) -> str:
    """JUnit XML of ``synth verify``: per spec one test case per requirement (its re-verified value against its
    limit) and one for the lock as a whole (hashes, values within tolerance, verdict).

    ``results`` holds (spec, :class:`synth.api.VerifyResult` or an error message) pairs.
    """
    return _document("synth verify", results, _verify_cases)


def write_verify_junit(path: str | Path, results: list) -> None:
    """Write :func:`verify_junit_xml` atomically."""
    write_text_atomic(path, verify_junit_xml(results))
