# One PID for all three IPMC position fingers: the form (6-1), tuned by the synthesis engine on the worst case.
description: >-
  The requirements of Section 5.3 (line 919) on every finger at once: overshoot < 20 %,
  10-90 % rise < 2.5 s, 5 % settling < 7.5 s, phase margin 60 deg, zero steady-state error,
  +/-3 V. The three hand-cut fingers differ (DC gains 0.292, 0.274, 0.225 mm/V); one controller
  that is right for all three survives a finger swap. Steps of Figs. 6-1/6-2 and the ramp of Fig. 6-4.
plants: [ipmc1-position, ipmc2-position, ipmc3-position]
controller:
  family: pid
  form: zoh                  # eq. (6-1): Kc (Kp + Ki Ts/(z-1) + Kd (z-1)/(T (z - e^(-Ts/T))))
  derivative_filter: {min: 1 ms, max: 1 s}   # T of (5-3)/(6-1), searched (the dissertation fixes 10 ms)
  anti_windup: auto          # back-calculation; the saturated-mode factor 1 - Ts Ka Ki is searched in [0, 0.98]
  engine: {restarts: 2}      # two differential-evolution runs: one (seed 0) settles in a basin 16 % slower
actuator: {min: -3 V, max: 3 V}
requirements:
  overshoot_max: 20 %
  undershoot_max: 25 %           # ours: the tip may not move the wrong way by more than a quarter of the step
  rise_time_max: 2.5 s
  settling_time_max: 7.5 s
  settling_band: 5 %
  zero_steady_state_error: true
  phase_margin_min: 60 deg
  peak_sensitivity_max: 2          # ours: at least 1/2 from -1 at every frequency, not only at crossovers
  crossover_max: 5 Hz              # ours: |L| < 1 above the band the model was identified in
scenarios:
  - name: step-plus-0.6mm
    duration: 20 s
    reference: [{at: 1 s, value: 0.6 mm}]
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
objective: fastest_settling
