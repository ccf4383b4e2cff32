# Settling in 0.3 s after a 0.6 mm step on finger 1 is physically impossible within +/-3 V:
# the LP of the physical limit proves it, and the spec declares that proof.
plant: ipmc1-position
controller: {family: pid, engine: {population: 16, generations: 15, local_evaluations: 120}}
actuator: {min: -3 V, max: 3 V}
requirements:
  overshoot_max: 20 %
  settling_time_max: 0.3 s
  phase_margin_min: 60 deg
scenarios:
  - {name: step-0.6mm, duration: 10 s, reference: [{at: 1 s, value: 0.6 mm}]}
expect_infeasible: [settling_time_physical_limit]
amplitude_checks:
  check: false
  reason: "this spec exercises the physical-limit proof of its one step; its 0.3 s settling is not asked of other sizes"
