# IPMC finger 1 blocked-force loop: linear MPC with hard +/-3 V limits, OSQP every sample.
description: >-
  Finger 1 tip force, mirroring ipmc1-force-pid: the time-domain requirements of Section 6.2 (overshoot < 20 %,
  10-90 % rise < 2.5 s, 5 % settling < 7.5 s), phase margin 60 deg, zero steady-state error,
  +/-3 V; scenarios are the 1 mN and 100 uN steps (Figs. 6-8, 6-9) and the grasp profile of Fig. 6-10.
plant: ipmc1-force
controller:
  family: mpc
  horizon: [25, 50]          # samples (0.1 s, 0.2 s); searched, as the position MPCs
  weights: {q: 1e8, rho: [1e-4, 10], sigma: [1e-2, 100]}   # output error; input deviation and move, searched.
                             # q = 1e8 per N^2 is 100 per mN^2: the QP then has the numbers of the position MPCs
                             # (q = 1 per mm^2 at 0.3 mm/V) times 100, against which OSQP's absolute tolerance 1e-6
                             # of the law is set; rho and sigma take the position specs' ranges times 100 (the law
                             # depends on rho/q and sigma/q; rho's default box scales with K0^2 for q = 1)
                             # and q = 1e6 gave a design with 18.3 % overshoot and PM 66.9 deg (here 78 deg)
  disturbance_noise: [1e-8, 1e-4]   # how fast the observer tracks a disturbance, searched (as in README's
                             # motor-mpc): at the default 1e-6 the loop met PM 60 deg and |L| < 1 above 5 Hz only
                             # with rho/q >= ~0.1, where the law's |1 - T(1)| rounds to 2.7e-5 % (limit 1e-6 %);
                             # below 1e-8 the designs estimated the disturbance so slowly (crossover near 0.06 Hz)
                             # that an independent rebuild of their loop (PM, Mt, noise gain) differed by 1e-6
  solve_time_budget_ms: 1.0  # p99 of the per-sample controller time must stay under this (Ts = 4 ms)
  basis: balanced            # the law's plant in balanced coordinates: in the canonical ones (states ~3e5 times
                             # the input at DC) its unconstrained law was rebuilt independently only to 6.7e-5
                             # below 0.03 Hz (README, "Badly scaled plants")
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
