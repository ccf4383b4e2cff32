# IPMC finger 2 blocked-force loop designed for the finger as it drifts: gain, time constants and the printed digits.
description: >-
  Finger 2 tip force with the time-domain requirements of Section 6.2 (overshoot < 20 %,
  10-90 % rise < 2.5 s, 5 % settling < 7.5 s), phase margin 60 deg, zero steady-state error,
  +/-3 V, on the 1 mN and 100 uN steps (Figs. 6-8, 6-9) and the grasp profile of Fig. 6-10; and
  what the rig adds: one sample of computation delay, the load cell's noise, a load step at the
  plant input, robust stability against the dynamics the identification did not see, and every
  member of three uncertainty sets held to every requirement.
plant: ipmc2-force
controller:
  family: pid
  form: zoh                  # eq. (6-1): Kc (Kp + Ki Ts/(z-1) + Kd (z-1)/(T (z - e^(-Ts/T))))
  derivative_filter: {min: 1 ms, max: 1 s}
  anti_windup: auto
  setpoint_weights: {b: 1, c: 0}   # D on the measurement only, as in ipmc2-force-pid
  measurement_filter: true   # F(s) = 1/(T_f s + 1)^2 on the load cell reading, T_f searched
actuator: {min: -3 V, max: 3 V}
computation_delay: 1 sample      # ours: y_k is measured, u_k applied one 4 ms sample later
requirements:
  overshoot_max: 20 %
  rise_time_max: 2.5 s
  settling_time_max: 7.5 s
  settling_band: 5 %
  zero_steady_state_error: true
  phase_margin_min: 60 deg
  peak_sensitivity_max: 2          # ours: at least 1/2 from -1 at every frequency
  crossover_max: 5 Hz              # ours: |L| < 1 above the band the model was identified in
  unmodelled_dynamics: {in_band: 20 %, beyond: 200 %, from: 2}   # ours: robust stability, |W T| < 1
  input_noise_rms_max: 0.05 V      # ours: see the noisy scenario
  peak_error_max: 0.5 mN           # ours: a load may not take away half the 1 mN grasp force
  recovery_time_max: 7.5 s         # ours: a load is rejected as fast as a step must settle
  recovery_band: 50 uN             # ours: the 5 % band of the 1 mN grasp it holds
scenarios:
  - name: step-3.1mN-saturating          # the voltage stays at its limit for a while: anti-windup at work
    duration: 20 s
    reference: [{at: 1 s, value: 3.1 mN}]   # of the 3.35 mN a -20 % gain member holds at 3 V (4.19 mN nominal)
  - name: step-1mN
    duration: 20 s
    reference: [{at: 1 s, value: 1 mN}]
  - name: step-100uN
    duration: 20 s
    reference: [{at: 1 s, value: 100 uN}]
  - name: grasp-profile
    duration: 48 s
    reference:                  # approach, grasp, release (Fig. 6-10)
      - {at: 18 s, value: 100 uN}
      - {at: 28 s, value: 1 mN}
      - {at: 38 s, value: 500 uN}
  - name: load-minus-0.6V-noisy     # a 0.6 V load (10 % of the 6 V range) against the tip holding 1 mN
    duration: 25 s
    reference: [{at: 1 s, value: 1 mN}]
    load: [{at: 11 s, value: -0.6 V}]
    noise_std: 10 uN                # ASSUMED: the load cell's stated accuracy (0.01 mN, line 293) read as a noise std
    noise_seed: 1
objective: fastest_settling
nominal: ipmc2-force-pid                # the price of robustness is stated against this finger's nominal PID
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
  - name: rounding-4digits         # the models the printed 4 digits of Table 4-3 cannot tell apart
    perturb: rounding
    digits: 4
    samples: 50               # all 50 passing give a 95 % lower bound of 0.942
    seed: 1
    design_samples: 0        # random design members: none; the pool's cutting planes instead
    design_pool: 20
    min_pass_fraction: 90 %
