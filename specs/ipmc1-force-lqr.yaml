# IPMC finger 1 blocked-force loop: integrator-augmented LQR with observer (5-5), weights chosen by the tool.
description: >-
  Finger 1 tip force, mirroring ipmc1-force-pid: the time-domain requirements of Section 6.2 (overshoot < 20 %,
  10-90 % rise < 2.5 s, 5 % settling < 7.5 s), phase margin 60 deg, zero steady-state error,
  +/-3 V; scenarios are the 1 mN and 100 uN steps (Figs. 6-8, 6-9) and the grasp profile of Fig. 6-10.
plant: ipmc1-force
controller:
  family: lqr
  weights: {structure: output, r: 1}   # q and q_i searched in their default boxes, which scale with the plant's
                             # gain (1e-4..1e2 and 1e-6..1e1 over K0^2, K0 about 1e-3 N/V); the position specs'
                             # q: [1e-4, 1e3] was written for K0 about 0.3 mm/V and would miss these by 1e6
  observer: kalman           # a steady-state Kalman gain: process noise at the input (1 V^2) against the load
  kalman: {process: 1, measurement: 1e-9}   # cell's (32 uN)^2 puts two observer poles near the plant's zeros
                             # (0.991, 0.951) and a pair at 0.56 +/- 0.10j (24 Hz). Observer poles at the slowest
                             # controller poles / factor met PM 60 deg only with the factor at the low end of
                             # [1.001, 10] (an observer as slow as the loop)
  basis: balanced            # the plant in balanced coordinates: its canonical states are ~3e5 times the input
                             # at DC with C ~ 1e-5 N per state, where Q's 1e-9 I outweighed q C'C 12-fold and the
                             # controller's matrices span 1e-5..1e6 (README, "Badly scaled plants")
  engine: {population: 16, generations: 12, local_evaluations: 100, local_starts: 1}   # a sixth of the
                             # default budget (with observer poles the default's 2061 evaluations reached
                             # the same worst settling to 0.02 % on finger 1)
actuator: {min: -3 V, max: 3 V}
requirements:
  overshoot_max: 20 %
  rise_time_max: 2.5 s
  settling_time_max: 7.5 s
  settling_band: 5 %
  zero_steady_state_error: true
  phase_margin_min: 60 deg
  peak_sensitivity_max: 2          # ours: at least 1/2 from -1 at every frequency, not only at crossovers
  crossover_max: 5 Hz              # ours: |L| < 1 above the band the model was identified in
scenarios:
  - name: step-3.3mN-saturating          # the voltage stays at its limit for a while: anti-windup at work
    duration: 20 s
    reference: [{at: 1 s, value: 3.3 mN}]   # 89 % of the 3.71 mN that +/-3 V holds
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
objective: fastest_settling
