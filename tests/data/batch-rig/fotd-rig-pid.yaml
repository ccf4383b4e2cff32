# Every requirement a rig needs, and every kind of uncertainty set, on a plant of the benchmark batch:
# e^(-0.5 s)/(1 + 0.5 s) (benchmarks/batch/plants/fotd-tau0.5.yaml, copied by the test with an identified band).
plant: plants/fotd-tau0.5.yaml
controller: {family: pid, measurement_filter: true, engine: {population: 16, generations: 15, local_evaluations: 120}}
actuator: {min: -2 V, max: 2 V}
computation_delay: 1 sample
requirements:
  overshoot_max: 20 %
  settling_time_max: 8 s
  settling_band: 2 %
  zero_steady_state_error: true
  phase_margin_min: 45 deg
  peak_sensitivity_max: 1.8
  complementary_peak_max: 1.5
  disk_margin_min: 25 deg
  noise_gain_max: 20
  unmodelled_dynamics: {in_band: 20 %, beyond: 200 %, from: 2}
  input_noise_rms_max: 0.5 V
  peak_error_max: 1 mm
  iae_max: 5
  recovery_time_max: 15 s
  recovery_band: 0.05 mm
scenarios:
  - {name: unit-step, duration: 16.5 s, reference: [{at: 0.5 s, value: 1 mm}]}
  - {name: load-step, duration: 30 s, reference: [{at: 0.5 s, value: 0.5 mm}], load: [{at: 15 s, value: -0.2 V}], noise_std: 1 um}
uncertainty:
  - {perturb: gain, amount: 20 %, samples: 20, seed: 0}
  - {perturb: time_constant, amount: 20 %, samples: 20, seed: 0}
  - {perturb: rounding, digits: 3, samples: 20, seed: 0}
