"""The ranking of a plant's committed designs: the rule's order, the committed yield file, the index tables."""
import json
import re
from html.parser import HTMLParser
from pathlib import Path

from synth.report.pages import RANKING_COLUMNS, index_html, index_markdown
from synth.report.ranking import (RULE, YIELD_FILE, choice_line, left_out_reason, lock_sha256, plant_groups, rank,
                                  read_yields, valid_yields, yield_set)

ROOT = Path(__file__).resolve().parents[2]
CONTROLLERS = ROOT / "controllers"


def _row(name, passed, lb, settling):
    return {"name": name, "family": "pid", "verdict": "pass" if passed else "fail", "passed": passed,
            "yield_lb": lb, "yield_k": None if lb is None else 1, "yield_n": None if lb is None else 1,
            "settling_s": settling}


def test_the_rule_orders_pass_first_then_the_yield_bound_then_settling():
    rows = [
        _row("fails-but-robust-and-fast", False, 0.99, 0.1),   # the best numbers, yet its verdict is fail
        _row("passes-slow", True, 0.50, 3.0),
        _row("passes-fast", True, 0.50, 1.0),                 # ties on the bound with passes-slow: settling decides
        _row("passes-robust-slow", True, 0.90, 9.0),          # the highest bound among the passing: first
        _row("passes-no-yield", True, None, 0.05),            # a missing yield ranks below any counted one
        _row("passes-never-settles", True, 0.50, float("inf")),
    ]
    order = [r["name"] for r in rank(rows)]
    assert order == ["passes-robust-slow", "passes-fast", "passes-slow", "passes-never-settles", "passes-no-yield",
                     "fails-but-robust-and-fast"]
    assert [r["name"] for r in rank(list(reversed(rows)))] == order
    line = choice_line("p", rank(rows))
    assert line.startswith("p: put passes-robust-slow (pid) on the rig: it passes (5 of 6 designs pass)")
    assert "above 50.0 % of the next, passes-fast" in line
    tie = choice_line("p", rank(rows[1:3]))
    assert "tied with passes-slow" in tie and "settles sooner" in tie


def _locks():
    return {f.stem: json.loads(f.read_text()) for f in sorted(CONTROLLERS.glob("*.json"))}


def test_the_committed_yield_file_has_a_current_entry_for_every_ranked_lock():
    entries = read_yields(CONTROLLERS)["entries"]
    locks = _locks()
    ranked = {s for s, c in locks.items() if left_out_reason(c) is None}
    assert ranked and set(entries) == ranked, "run `synth rank` and commit " + str(YIELD_FILE)
    for stem in sorted(ranked):
        e = entries[stem]
        assert e["lock_sha256"] == lock_sha256(CONTROLLERS / f"{stem}.json"), \
            f"{stem}: its yield entry is of another lock (stale): run `synth rank` and commit {YIELD_FILE}"
        assert e["set"] == yield_set(locks[stem])
        assert isinstance(e["passed_members"], int) and isinstance(e["samples"], int)
        assert 0 <= e["passed_members"] <= e["samples"] and 0.0 <= e["lower_bound"] <= e["passed_members"] / e["samples"]
    # the file is written sorted and stable: an unchanged set of locks gives the same bytes
    text = (CONTROLLERS / YIELD_FILE).read_text()
    assert list(json.loads(text)["entries"]) == sorted(entries)


class _Tables(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tables, self._in, self._th = [], False, None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table" and a.get("class") == "ranking":
            self.tables.append({"plant": a["data-plant"], "head": [], "rows": 0})
            self._in = True
        if self._in and tag == "th":
            self._th = ""
        if self._in and tag == "tr":
            self.tables[-1]["rows"] += 1

    def handle_data(self, data):
        if self._th is not None:
            self._th += data

    def handle_endtag(self, tag):
        if tag == "th" and self._th is not None:
            self.tables[-1]["head"].append(self._th)
            self._th = None
        if tag == "table":
            self._in = False


def test_the_index_has_a_ranked_table_per_plant_from_the_committed_certificates():
    locks = _locks()
    groups, left = plant_groups(locks, valid_yields(CONTROLLERS))
    plants = sorted({c["plant"] for c in locks.values() if left_out_reason(c) is None})
    assert [g["plant"] for g in groups] == plants
    assert sorted(s for s, _ in left) == sorted(s for s, c in locks.items() if left_out_reason(c) is not None)
    ranking = {"groups": groups, "left_out": left}
    md = index_markdown([], ranking)
    assert RULE in md
    header = "| " + " | ".join(RANKING_COLUMNS) + " |"
    assert md.count(header) == len(plants)
    for g in groups:
        best = g["rows"][0]
        assert f"**Rig choice:** {g['plant']}: put {best['name']} ({best['family']}) on the rig" in md
        assert all(r["yield_lb"] is not None for r in g["rows"]), g["plant"]
        assert all(r["compile_s"] is None for r in g["rows"])  # not compiled here: shown as "-"
    for stem, _ in left:
        assert f"{stem} is not ranked:" in md
    assert "No yield is counted yet" not in md
    assert "No yield is counted yet" in index_markdown([], dict(ranking, yields_kept=False))
    p = _Tables()
    p.feed(index_html([], ranking))
    assert [t["plant"] for t in p.tables] == plants
    for t, g in zip(p.tables, groups):
        assert t["head"] == list(RANKING_COLUMNS) and t["rows"] == 1 + len(g["rows"])
    assert len(re.findall(r"<p class='choice'><b>Rig choice:</b>", index_html([], ranking))) == len(plants)

