# The three-finger gripper's pick-and-place with, per finger and loop, the committed design the index ranks first
# (README, "Which design to put on the rig": verdict pass first, then the yield's lower bound under gain +/-20 %,
# then worst settling); tests/test_gripper.py checks these names against the ranking.
description: >-
  The pick-and-place of gripper-pick-and-place.yaml with the best-ranked design of each finger's
  position and force loop: the -robust designs (finger 1's position LQR, finger 3's position MPC,
  PIDs in the other loops), designed for the finger as it drifts (gain, time constants, printed
  digits), with one sample of computation delay in both loops.
kind: gripper-sequence
fingers:   # per finger: its two models, and the spec of each loop whose committed controller it runs
  - name: finger1
    plants: {position: ipmc1-position, force: ipmc1-force}
    position_spec: specs/ipmc1-position-robust.yaml
    force_spec: specs/ipmc1-force-robust.yaml
    object_at: 0.20 mm
  - name: finger2
    plants: {position: ipmc2-position, force: ipmc2-force}
    position_spec: specs/ipmc2-position-robust.yaml
    force_spec: specs/ipmc2-force-robust.yaml
    object_at: 0.20 mm
  - name: finger3
    plants: {position: ipmc3-position, force: ipmc3-force}
    position_spec: specs/ipmc3-position-mpc-robust.yaml
    force_spec: specs/ipmc3-force-robust.yaml
    object_at: 0.15 mm
actuator: {min: -3 V, max: 3 V}
phases:
  approach_at: 2 s       # position regulated to zero before (the dissertation initialises for 18-20 s)
  approach_ramp: 1 s      # on a step, finger 3's position MPC meets the object at its 3 V limit, where no force can be
  #                        added (u_at_contact_V 3.0); on this ramp every finger touches at 0.86-1.3 V
  approach_to: 0.25 mm   # commanded 50-100 um beyond the object surfaces, so each tip reaches its object
  touch_force: 100 uN    # force reference from the moment of contact (Fig. 6-10, t = 18 s)
  grasp_at: 12 s
  grasp_force: 1 mN      # Fig. 6-10, t = 28 s
  release_at: 24 s       # unload: force reference to zero (Fig. 6-10 steps down at t = 38 s)
  unload_force: 10 uN    # then position control takes over and retracts
  release_to: 0 mm       # retract (Fig. 6-14, last step)
  duration: 36 s
requirements:
  contact_within: 2.5 s  # the position loop's rise-time requirement
  touch: {overshoot_max: 20 %, rise_time_max: 2.5 s, settling_time_max: 7.5 s, settling_band: 5 %}
  grasp: {overshoot_max: 20 %, rise_time_max: 2.5 s, settling_time_max: 7.5 s, settling_band: 5 %}
  hold_error_max: 50 uN  # 5 % of the grasp force, from the grasp step's settling to release
  unload_within: 2.5 s
  # Retract: rise and settling as for any position step. Overshoot is reported, not required: it
  # moves the tip away from the object (past the open position), and after a 12 s hold at 1 mN the
  # strip's slow modes are charged, so a PID tuned for steps from rest overshoots on the retract.
  release: {rise_time_max: 2.5 s, settling_time_max: 7.5 s, settling_band: 5 %}
  switch_jump_max: 0.05 V
