# The PI for a slow lag: the fastest design the phase margin allows lies beyond the default gain box (Kp K0 <= 100)
plant: plants/slow-lag.yaml
controller: {family: pid, derivative: false, engine: {population: 16, generations: 15, local_evaluations: 120}}
actuator: {min: -1000 V, max: 1000 V}
requirements:
  settling_time_max: 5 s
  zero_steady_state_error: true
  phase_margin_min: 60 deg
scenarios:
  - {name: unit-step, duration: 3 s, reference: [{at: 0.5 s, value: 1 mm}]}
objective: fastest_settling
