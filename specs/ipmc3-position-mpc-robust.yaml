# IPMC finger 3 position loop designed for the finger as it drifts: gain, time constants and the printed digits.
# The requirements and sets of ipmc3-position-robust.yaml (an LQR) with the controller of ipmc3-position-mpc.yaml:
# the MPC settles faster than that LQR, but its compile runs OSQP at every saturated sample of the pool's and the
# sets' members, well beyond the 15 s the six -robust specs compile in (README, "The -robust finger designs").
description: >-
  Finger 3 tip position with the requirements of Section 5.3 (line 919): overshoot < 20 %,
  10-90 % rise < 2.5 s, 5 % settling < 7.5 s, phase margin 60 deg, zero steady-state error,
  +/-3 V, on the macro and micro steps of Figs. 6-1/6-2 and the ramp of Fig. 6-4; and what the rig
  adds: one sample of computation delay, the laser's 10 um sensor noise, a load step at the plant
  input, robust stability against the dynamics the identification did not see, and every member
  of three uncertainty sets held to every requirement.
plant: ipmc3-position
controller:
  family: mpc
  horizon: [25, 50]          # samples (0.1 s, 0.2 s); searched
  weights: {q: 1, rho: [1e-6, 1e-1], sigma: [1e-4, 1]}   # output error; input deviation and move, searched
  solve_time_budget_ms: 1.0  # p99 of the per-sample controller time must stay under this (Ts = 4 ms)
actuator: {min: -3 V, max: 3 V}
computation_delay: 1 sample      # ours: y_k is measured, u_k applied one 4 ms sample later
requirements:
  overshoot_max: 20 %
  undershoot_max: 25 %           # ours: the tip may not move the wrong way by more than a quarter of the step
  rise_time_max: 2.5 s
  settling_time_max: 7.5 s
  settling_band: 5 %
  zero_steady_state_error: true
  phase_margin_min: 60 deg
  peak_sensitivity_max: 2          # ours: at least 1/2 from -1 at every frequency
  crossover_max: 5 Hz              # ours: |L| < 1 above the band the model was identified in
  unmodelled_dynamics: {in_band: 20 %, beyond: 200 %, from: 2}   # ours: robust stability, |W T| < 1
  input_noise_rms_max: 0.05 V      # ours: see the noisy scenario
  peak_error_max: 0.75 mm          # ours: the load moves the tip before feedback can act (see the load scenario)
  recovery_time_max: 7.5 s         # ours: a load is rejected as fast as a step must settle
  recovery_band: 15 um             # ours: the 5 % band of the 0.3 mm level it holds
scenarios:
  - name: step-plus-0.5mm-saturating       # the voltage stays at its limit: anti-windup at work
    duration: 20 s
    reference: [{at: 1 s, value: 0.5 mm}]  # 93 % of the 0.540 mm a -20 % gain member holds at 3 V (0.6 mm: beyond it)
  - name: step-minus-0.3mm
    duration: 20 s
    reference: [{at: 1 s, value: -0.3 mm}]
  - name: step-plus-100um
    duration: 20 s
    reference: [{at: 1 s, value: 100 um}]
  - name: step-minus-50um
    duration: 20 s
    reference: [{at: 1 s, value: -50 um}]
  - name: ramp-3.33um-per-s
    duration: 40 s
    reference: [{at: 1 s, value: 100 um, ramp: 30 s}]   # 0 -> 100 um in 30 s (Fig. 6-4)
    requirements:
      tracking_error_max: 10 um   # ours: below the laser sensor's 10 um noise std
  - name: load-minus-0.6V-noisy     # a 0.6 V load (10 % of the 6 V range) against the tip holding 0.3 mm
    duration: 25 s
    reference: [{at: 1 s, value: 0.3 mm}]
    load: [{at: 11 s, value: -0.6 V}]
    noise_std: 10 um                # the laser distance sensor's noise std
    noise_seed: 1
objective: fastest_settling
nominal: ipmc3-position-mpc                # the price of robustness is stated against this finger's nominal MPC
uncertainty:
  - name: gain-20pct               # hydration changes the gain
    perturb: gain
    amount: 20 %
    samples: 50               # all 50 passing give a 95 % lower bound of 0.942
    seed: 1
    design_corners: true
    design_samples: 0        # random design members: none; the corners and the pool's cutting planes instead
    design_pool: 60          # after each design, the members of these 60 it fails join synthesis
    min_pass_fraction: 90 %
  - name: time-constant-20pct      # the strip 20 % faster or slower
    perturb: time_constant
    amount: 20 %
    samples: 50               # all 50 passing give a 95 % lower bound of 0.942
    seed: 1
    design_corners: true
    design_samples: 0        # random design members: none; the corners and the pool's cutting planes instead
    design_pool: 60          # after each design, the members of these 60 it fails join synthesis
    min_pass_fraction: 90 %
  - name: rounding-4digits         # the models the printed 4 digits of (4-22) cannot tell apart (DC gain within 2 %)
    perturb: rounding
    digits: 4
    samples: 50               # all 50 passing give a 95 % lower bound of 0.942
    seed: 1
    design_samples: 0        # random design members: none; the pool's cutting planes instead
    design_pool: 20
    min_pass_fraction: 90 %
