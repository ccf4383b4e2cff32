"""JUnit XML of compile results: one test suite per spec, one test case per requirement."""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from .files import write_text_atomic
from .pages import requirements_rows

__all__ = ["junit_xml", "write_junit"]


def junit_xml(results: list) -> str:
    """JUnit XML text for a list of (spec, certificate or error message) pairs."""
    root = ET.Element("testsuites", name="synth")
    total = failures = errors = 0
    for spec, cert in results:
        suite = ET.SubElement(root, "testsuite", name=str(spec))
        n = f = er = 0
        if isinstance(cert, str):
            tc = ET.SubElement(suite, "testcase", classname=str(spec), name="load")
            ET.SubElement(tc, "error", message=cert).text = cert
            n, er = 1, 1
        else:
            expected = cert.get("expected_infeasible_ok")
            for r in requirements_rows(cert):
                tc = ET.SubElement(suite, "testcase", classname=str(spec), name=f"{r['where']}: {r['name']}")
                n += 1
                if r.get("advisory") and not r["passed"]:
                    ET.SubElement(tc, "skipped", message="advisory (wall-clock timing): " + r.get("detail", ""))
                elif not r["passed"] and not expected:
                    f += 1
                    msg = f"{r['name']} = {r['value']} {r['unit']}, limit {r['limit']}"
                    ET.SubElement(tc, "failure", message=msg, type="requirement").text = r.get("detail", msg)
                elif not r["passed"]:
                    ET.SubElement(tc, "skipped", message="spec declares this infeasible")
            for d in cert.get("diagnosis", []):
                tc = ET.SubElement(suite, "testcase", classname=str(spec), name=f"diagnosis: {d['requirement']}")
                n += 1
                if not expected:
                    f += 1
                    ET.SubElement(tc, "failure", message=d["message"], type="diagnosis")
        suite.set("tests", str(n))
        suite.set("failures", str(f))
        suite.set("errors", str(er))
        total, failures, errors = total + n, failures + f, errors + er
    root.set("tests", str(total))
    root.set("failures", str(failures))
    root.set("errors", str(errors))
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def write_junit(path: str | Path, results: list) -> None:
    write_text_atomic(path, junit_xml(results))
