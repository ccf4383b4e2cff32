# IPMC finger 1 with the spoon tip (pick-hold-drop demonstration, Section 6.3): a PID in the form (6-1),
# tuned by the synthesis engine; the published integral controller C_1p of (6-5) beside it.
description: >-
  Finger 1 with spoon tip, model G_1p of eq. (6-4) (K. S. Yun, dissertation, Texas A&M, 2006), with
  the requirements of Section 5.3: overshoot < 20 %, 10-90 % rise < 2.5 s, 5 % settling < 7.5 s,
  phase margin 60 deg, zero steady-state error, +/-3 V. ASSUMPTION: (6-4) does not state its
  output unit; the plant file assumes mm (the reasoning is in its notes). No verdict of this spec
  depends on that assumption: every reference is the position a steady voltage holds (DC gain
  2.899 per V times that voltage, written as a bare number in the output unit) and no requirement
  is written in absolute output units, so the simulated loop, saturation included, is the same
  whatever the unit. Only the unit labels (mm) of the certificate, CSVs and plots rest on it.
plant: ipmc1-position-spoon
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
  # no crossover_max (ours in the other finger specs): see the comment at the end of the file
scenarios:
  # Step sizes: the spoon models were identified with a 1 V chirp (0.01-1 Hz), so the largest step is the
  # position a steady 1 V holds; none needs more than 1 V to hold (the other finger specs' saturating step
  # near the +/-3 V limit would extrapolate the model to three times its identification amplitude).
  - name: step-1V-position          # the position a steady 1 V holds (the pick-hold-drop step)
    duration: 20 s
    reference: [{at: 1 s, value: 2.9}]      # 2.899 per V x 1 V (output unit; mm assumed)
  - name: step-minus-0.5V-position  # the other direction, half as far
    duration: 20 s
    reference: [{at: 1 s, value: -1.45}]     # 2.899 per V x -0.5 V
  - name: step-0.1V-position        # a micro step, a tenth of the 1 V step
    duration: 20 s
    reference: [{at: 1 s, value: 0.29}]     # 2.899 per V x 0.1 V
objective: fastest_settling
compare_with:
  name: "C_1p of (6-5)"
  source: "K. S. Yun, dissertation, Texas A&M, 2006, eq. (6-5)"
  num: [0.00057, 0.001049]
  den: [1, -1]
  note: >-
    As printed: an integral controller, no anti-windup. With G_1p the loop is stable (max |pole|
    0.9954); |L| crosses 1 at 0.187 Hz (PM 90.7 deg), 15.0 Hz (-60.2 deg) and 44.7 Hz (60.07 deg):
    the published 60 deg is the 44.7 Hz crossover, outside the identified band; Ms 2.33.
# Why finger 1 has no crossover_max. The other finger specs require |L| < 1 above the identified band;
# here that is 1 Hz, and fingers 2 and 3 meet it. |G_1p| grows from 2.9 per V at DC to about 1000 per V
# at 20-30 Hz (the 22 Hz resonance, far outside the 0.01-1 Hz band), and a PID's integral term falls
# only as 1/f: with that requirement the search's best keeps |L| >= 1 up to 38.7 Hz and misses the rise
# time (2.505 s against 2.5 s), "crossover conflicts with the other requirements" (not a proof). The
# published C_1p also crosses over at 15.0 and 44.7 Hz. Without the requirement, the phase margin and
# Ms of this spec still count every crossover, in the band or not: the design, like C_1p, relies on the
# model above 1 Hz, and its certificate flags those crossovers as outside the identified band.
