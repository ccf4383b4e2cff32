# The new user's DC-motor stage (issue trial): saturating 1 rad and 0.1 rad steps. A PID tuned on them alone is
# nearly bang-bang and overshoots far more on a step small enough never to saturate: the amplitude checks see it.
plant: plants/motor-stage.yaml
controller: {family: pid}
actuator: {min: -12 V, max: 12 V}
requirements:
  overshoot_max: 10 %
  rise_time_max: 0.1 s
  settling_time_max: 0.3 s
  settling_band: 2 %
  zero_steady_state_error: true
  phase_margin_min: 50 deg
scenarios:
  - {name: step-1rad, duration: 1 s, reference: [{at: 0.1 s, value: 1 rad}]}
  - {name: step-0.1rad, duration: 1 s, reference: [{at: 0.1 s, value: 0.1 rad}]}
objective: fastest_settling
