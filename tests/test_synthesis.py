"""Synthesis rounds: the design pool's cutting planes (members a design fails join the next solve)."""
import json

from synth.certificate import design_from_certificate
from synth.lock import with_joined_pool
from synth.spec.load import load_problem
from synth.synthesis import POOL_JOIN, _failing_pool_members
from synth.verify.montecarlo import controller_part, verify_members

SPEC = """\
plant: ipmc3-position
controller: {family: pid}
actuator: {min: -3 V, max: 3 V}
requirements: {overshoot_max: 5 %, phase_margin_min: 60 deg}
scenarios:
  - {name: step-0.3mm, duration: 6 s, reference: [{at: 1 s, value: 0.3 mm}]}
uncertainty:
  - {name: wide-gain, perturb: gain, amount: 60 %, samples: 5, seed: 3, design_samples: 1, design_pool: 12}
"""


def test_the_pool_members_a_design_fails_join_the_worst_first(tmp_path):
    spec = tmp_path / "pool.yaml"
    spec.write_text(SPEC)
    problem = load_problem(spec)
    (us,) = problem.uncertainty
    assert len(us.pool) == 12 and [m.name.split("]")[0][-3:] for m in us.pool][:2] == ["[d1", "[d2"]
    assert problem.design_members[0].name.split("]")[0].endswith("[d0")  # the design sample: draw 0 of the stream
    lock = json.loads(open("controllers/ipmc3-position-pid.json").read())
    design = design_from_certificate(lock, problem)
    rows = verify_members(problem, controller_part(problem, design), us.pool)
    failing = sorted((r["worst_relative_slack"], m.name) for r, m in zip(rows, us.pool) if not r["passed"])
    assert len(failing) > POOL_JOIN  # a nominal design fails much of a +/-60 % gain set
    joined = _failing_pool_members(problem, design)
    assert [m.name for m in joined] == [n for _, n in failing[:POOL_JOIN]]
    # a lock that records them is re-checked on the same design members, in the same order
    cert = {"verification": {"uncertainty": [{"design_pool": {"size": 12,
                                                               "joined_synthesis": [m.name for m in joined]}}]}}
    again, missing = with_joined_pool(problem, cert)
    assert not missing and [m.name for m in again.design_members[1:]] == [m.name for m in joined]
    assert with_joined_pool(again, cert)[0].design_members == again.design_members  # not added twice
    cert["verification"]["uncertainty"][0]["design_pool"]["joined_synthesis"].append("ipmc3-position~gain[d99]")
    assert with_joined_pool(problem, cert)[1] == ["ipmc3-position~gain[d99]"]
