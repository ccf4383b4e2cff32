"""Reports of a compiled spec: files exist, the HTML's images exist, its table is the certificate's, JUnit parses."""
import json
import re
import xml.etree.ElementTree as ET
from html.parser import HTMLParser

import numpy as np
import pytest

from synth.cli import main


class _Collect(HTMLParser):
    def __init__(self):
        super().__init__()
        self.imgs, self.rows, self._row, self._in_req, self._cell = [], [], None, False, None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.imgs.append(a["src"])
        if tag == "table":
            self._in_req = a.get("id") == "requirements"
        if self._in_req and tag == "tr":
            self._row = []
        if self._in_req and tag == "td":
            self._cell = ""

    def handle_data(self, data):
        if self._cell is not None:
            self._cell += data

    def handle_endtag(self, tag):
        if tag == "td" and self._cell is not None:
            self._row.append(self._cell)
            self._cell = None
        if tag == "tr" and self._row:
            self.rows.append(self._row)
            self._row = None
        if tag == "table":
            self._in_req = False


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    d = tmp_path_factory.mktemp("rep")
    (d / "ctl" / "ranking").mkdir(parents=True)
    (d / "ctl" / "ranking" / "gain-20pct.json").write_text('{"entries": {}}')  # this directory keeps yields
    code = main(["compile", "tests/data/small-pid.yaml", "tests/data/impossible-pid.yaml", "--out", str(d / "build"),
                 "--controllers", str(d / "ctl"), "--junit", str(d / "junit.xml")])
    assert code == 1  # the impossible spec is not met
    return d


def test_report_files_and_images_exist(built):
    out = built / "build" / "small-pid"
    for f in ("step.png", "control.png", "bode.png", "nyquist.png", "report.md", "report.html"):
        assert (out / f).is_file() and (out / f).stat().st_size > 0
    p = _Collect()
    p.feed((out / "report.html").read_text())
    assert set(p.imgs) == {"step.png", "control.png", "bode.png", "nyquist.png"}
    for i in p.imgs:
        assert (out / i).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_requirements_table_matches_certificate(built):
    out = built / "build" / "small-pid"
    cert = json.loads((out / "controller.json").read_text())
    p = _Collect()
    p.feed((out / "report.html").read_text())
    expected = [r for s in cert["verification"]["scenarios"] for r in s["requirements"]] + \
        cert["verification"]["frequency"]["requirements"]
    assert len(p.rows) == len(expected)
    for row, r in zip(p.rows, expected):
        assert row[1] == r["name"]
        assert float(row[3]) == pytest.approx(r["value"], rel=1e-3, abs=1e-12)
        assert row[6].split()[0] == ("pass" if r["passed"] else "FAIL")


def test_index_links_every_spec(built):
    html = (built / "build" / "index.html").read_text()
    links = re.findall(r"href='([^']+)'", html)
    assert sorted(set(links)) == ["impossible-pid/report.html", "small-pid/report.html"]
    for link in links:
        assert (built / "build" / link).is_file()


def test_index_ranks_the_committed_design_with_its_yield_and_plots(built):
    """The passing spec's lock is ranked on its plant (the failed one wrote no lock); its yield was counted once."""
    md = (built / "build" / "index.md").read_text()
    row = next(ln for ln in md.splitlines() if ln.startswith("| 1 | [small-pid]"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[12].endswith("(100/100)") and cells[14] != "-"  # yield counted; compile time of this run
    assert "**Rig choice:** ipmc3-position: put small-pid (pid) on the rig: it passes" in md
    assert "impossible-pid](impossible-pid" not in md.split("## Which design")[1]
    for png in ("small-pid/bode.png", "small-pid/step.png"):  # one design: its own plots, nothing to overlay
        assert f"![{png}]({png})" in md.split("## Which design")[1]
    entry = json.loads((built / "ctl" / "ranking" / "gain-20pct.json").read_text())["entries"]["small-pid"]
    assert entry["passed_members"] == 100 and entry["samples"] == 100


def test_junit_parses_and_counts_failures(built):
    root = ET.parse(built / "junit.xml").getroot()
    assert root.tag == "testsuites"
    suites = {s.get("name"): s for s in root.findall("testsuite")}
    assert int(suites["tests/data/small-pid.yaml"].get("failures")) == 0
    bad = suites["tests/data/impossible-pid.yaml"]
    assert int(bad.get("failures")) >= 1
    assert any(tc.find("failure") is not None and "settling_time" in tc.get("name") for tc in bad.findall("testcase"))
    assert int(root.get("tests")) == sum(int(s.get("tests")) for s in suites.values())


def test_report_regenerates_from_certificate(built, capsys):
    out = built / "build" / "small-pid"
    (out / "report.html").unlink()
    (out / "bode.png").unlink()
    assert main(["report", str(out), "--controllers", str(built / "ctl")]) == 0
    assert (out / "report.html").is_file() and (out / "bode.png").is_file()
    # the index again, its yield from the file the compile wrote; no compile here, so no compile time
    row = next(ln for ln in (built / "build" / "index.md").read_text().splitlines() if ln.startswith("| 1 | [small"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[12].endswith("(100/100)") and cells[14] == "-"


def test_report_of_missing_directory_is_input_error(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nothing")]) == 2
    assert "no controller.json" in capsys.readouterr().err


def test_bode_phase_is_wrapped_to_minus_360_0_without_joining_the_jumps():
    from synth.report.plots import wrapped_phase_deg
    import control
    # an integrator with a lag and a delay: the phase starts near -90 deg and falls through -360 deg
    G = control.tf([1.0], [1.0, 1.0, 0.0]) * control.tf(*control.pade(0.5, 8))
    f = np.logspace(-2, 1.2, 400)
    L = G(2j * np.pi * f)
    w = wrapped_phase_deg(L)
    ok = np.isfinite(w)
    assert np.all((w[ok] > -360.0) & (w[ok] <= 0.0))
    # the wrapped phase is the true phase modulo 360 deg (python-control's own phase, unwrapped)
    ref = np.degrees(np.unwrap(np.angle(L)))
    assert np.allclose(np.mod(w[ok] - ref[ok] + 180.0, 360.0) - 180.0, 0.0, atol=1e-9)
    w0 = 2 * np.pi * f[0]
    assert w[0] == pytest.approx(-90.0 - np.degrees(np.arctan(w0) + 0.5 * w0), abs=1e-3)
    # a NaN at each wrap, and only there
    assert np.sum(~ok) == np.sum(np.diff(np.ceil(ref / 360.0)) != 0) >= 1


def test_the_overlays_draw_every_design_of_a_plant():
    from synth.report.plots import bode_overlay, step_overlay
    c = json.loads(open("controllers/ipmc3-force-pid.json").read())
    d = json.loads(open("controllers/ipmc3-force-lqr.json").read())
    loops = [(n, x["controller"]["num"], x["controller"]["den"], x["plants"][0]["num"], x["plants"][0]["den"],
              x["controller"]["Ts"]) for n, x in (("pid", c), ("lqr", d))]
    t = np.linspace(0, 1, 200)
    curves = [(n, t, np.ones_like(t), 1 - np.exp(-k * t), np.exp(-k * t)) for n, k in (("pid", 5.0), ("lqr", 9.0))]
    for png in (bode_overlay(loops, (0.1, 10.0), "t"), step_overlay(curves, "N", "t")):
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
