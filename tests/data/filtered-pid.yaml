# A PID with a 20 ms measurement filter on a first-order lag (tests/data/plants/lag-0.2s): a quick compile
# (about 0.3 s) for the filter's tests; its measurement is noisy.
plant: plants/lag-0.2s.yaml
controller:
  family: pid
  setpoint_weights: {c: 0}
  measurement_filter: {time_constant: 20 ms}
  engine: {population: 10, generations: 4, local_evaluations: 30}
actuator: {min: -5 V, max: 5 V}
requirements: {overshoot_max: 10 %, settling_time_max: 1 s, zero_steady_state_error: true, phase_margin_min: 45 deg}
scenarios:
  - {name: step-noisy, duration: 1.5 s, reference: [{at: 0.1 s, value: 1 mm}], noise_std: 5 um, noise_seed: 3}
objective: fastest_settling
