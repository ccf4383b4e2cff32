# IPMC finger 2 blocked-force loop: integrator-augmented LQR with observer (5-5), weights chosen by the tool.
description: >-
  Finger 2 tip force, mirroring ipmc2-force-pid: the time-domain requirements of Section 6.2 (overshoot < 20 %,
  10-90 % rise < 2.5 s, 5 % settling < 7.5 s), phase margin 60 deg, zero steady-state error,
  +/-3 V; scenarios are the 1 mN and 100 uN steps (Figs. 6-8, 6-9) and the grasp profile of Fig. 6-10.
plant: ipmc2-force
controller:
  family: lqr
  weights: {structure: output, r: 1}   # q and q_i searched in their default boxes, which scale with the plant's
                             # gain (1e-4..1e2 and 1e-6..1e1 over K0^2, K0 about 1e-3 N/V); the position specs'
                             # q: [1e-4, 1e3] was written for K0 about 0.3 mm/V and would miss these by 1e6
  observer: poles
  observer_factor: 1.001     # observer poles = slowest controller poles / factor, fixed near 1 (a slow observer):
                             # with the position LQRs' [1.5, 10] the design lay on its lower bound and settled in
                             # 0.53 s against 0.471 s here (finger 1 found no design at all with that box)
  engine: {population: 16, generations: 12, local_evaluations: 100, local_starts: 1}   # a sixth of the
                             # default budget, for a compile in seconds: the default's 2061 evaluations (27 s)
                             # reached the same worst settling to 0.02 % on finger 1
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
  - name: step-3.7mN-saturating          # the voltage stays at its limit for a while: anti-windup at work
    duration: 20 s
    reference: [{at: 1 s, value: 3.7 mN}]   # 88 % of the 4.19 mN that +/-3 V holds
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
