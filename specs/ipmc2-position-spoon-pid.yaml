# IPMC finger 2 with the spoon tip (pick-hold-drop demonstration, Section 6.3): a PID in the form (6-1),
# tuned by the synthesis engine; the published integral controller C_2p of (6-5) beside it.
description: >-
  Finger 2 with spoon tip, model G_2p of eq. (6-4) (K. S. Yun, dissertation, Texas A&M, 2006), with
  the requirements of Section 5.3: overshoot < 20 %, 10-90 % rise < 2.5 s, 5 % settling < 7.5 s,
  phase margin 60 deg, zero steady-state error, +/-3 V. ASSUMPTION: (6-4) does not state its
  output unit; the plant file assumes mm (the reasoning is in its notes). No verdict of this spec
  depends on that assumption: every reference is the position a steady voltage holds (DC gain
  4.124 per V times that voltage, written as a bare number in the output unit) and no requirement
  is written in absolute output units, so the simulated loop, saturation included, is the same
  whatever the unit. Only the unit labels (mm) of the certificate, CSVs and plots rest on it.
plant: ipmc2-position-spoon
controller:
  family: pid
  form: zoh                  # eq. (6-1): Kc (Kp + Ki Ts/(z-1) + Kd (z-1)/(T (z - e^(-Ts/T))))
  derivative_filter: {min: 1 ms, max: 1 s}   # T of (5-3)/(6-1), searched (the dissertation fixes 10 ms)
  anti_windup: auto          # back-calculation; the saturated-mode factor 1 - Ts Ka Ki is searched in [0, 0.98]
  setpoint_weights: {b: 1, c: 0}   # D on the measurement only, as in the other finger specs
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
  crossover_max: 1 Hz              # ours: |L| < 1 above the band the model was identified in (chirp 0.01-1 Hz)
scenarios:
  # Step sizes: the spoon models were identified with a 1 V chirp (0.01-1 Hz), so the largest step is the
  # position a steady 1 V holds; none needs more than 1 V to hold (the other finger specs' saturating step
  # near the +/-3 V limit would extrapolate the model to three times its identification amplitude).
  - name: step-1V-position          # the position a steady 1 V holds (the pick-hold-drop step)
    duration: 20 s
    reference: [{at: 1 s, value: 4.12}]      # 4.124 per V x 1 V (output unit; mm assumed)
  - name: step-minus-0.5V-position  # the other direction, half as far
    duration: 20 s
    reference: [{at: 1 s, value: -2.06}]     # 4.124 per V x -0.5 V
  - name: step-0.1V-position        # a micro step, a tenth of the 1 V step
    duration: 20 s
    reference: [{at: 1 s, value: 0.412}]     # 4.124 per V x 0.1 V
objective: fastest_settling
compare_with:
  name: "C_2p of (6-5)"
  source: "K. S. Yun, dissertation, Texas A&M, 2006, eq. (6-5)"
  num: [0.001114, 0.00205]
  den: [1, -1]
  note: >-
    As printed: an integral controller, no anti-windup. With G_2p the loop is stable (max |pole|
    0.9889) with one gain crossover, 0.469 Hz, PM 60.01 deg; Ms 2.04.
