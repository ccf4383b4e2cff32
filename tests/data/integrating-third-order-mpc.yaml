# An MPC for a plant of tests/data/plants/ (integrating-third-order), located relative to this file.
plant: plants/integrating-third-order.yaml
controller:
  family: mpc
  horizon: [25, 50]
  weights: {q: 1, rho: [1e-6, 1e-1], sigma: [1e-4, 1]}
  disturbance_noise: [1e-12, 1e-6]   # searched with the weights: with 1e-6 fixed the loop kept PM 31 deg, Ms 2.5
  # disturbance_model: auto    # input here (the plant integrates: an output disturbance is not observable)
actuator: {min: -10 V, max: 10 V}
requirements:
  overshoot_max: 20 %
  settling_time_max: 10 s
  settling_band: 2 %
  zero_steady_state_error: true
  phase_margin_min: 45 deg
  peak_sensitivity_max: 2
scenarios:
  - {name: step-1mm, duration: 20 s, reference: [{at: 1 s, value: 1 mm}]}
objective: fastest_settling
