# A rig's requirements on a first-order lag: a sample of computation delay, sensor noise, a load step.
plant: plants/lag.yaml
controller: {family: pid, setpoint_weights: {b: 1, c: 0}, engine: {population: 12, generations: 8, local_evaluations: 60}}
actuator: {min: -10 V, max: 10 V}
computation_delay: 1 sample
requirements:
  overshoot_max: 20 %
  settling_time_max: 4 s
  zero_steady_state_error: true
  phase_margin_min: 35 deg
  input_noise_rms_max: 0.5 V
scenarios:
  - name: step-and-load
    duration: 12 s
    reference: [{at: 0.5 s, value: 1 mm}]
    load: [{at: 6 s, value: -0.5 V}]
    noise_std: 1 um
    requirements: {peak_error_max: 0.3 mm, iae_max: 0.3 mm s, recovery_time_max: 4 s, recovery_band: 0.02 mm}
objective: fastest_settling
