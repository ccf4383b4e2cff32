# The three-finger gripper's pick-and-place with every loop of every finger on its committed LQR (Figs. 6-10
# and 6-14).
# Object surfaces at 0.20/0.20/0.15 mm keep the contact voltage low enough that 1 mN stays within +/-3 V
# (finger 3: 0.918e-3 N/V, so 1 mN needs about 1.1 V above the contact voltage).
description: >-
  The pick-and-place of gripper-pick-and-place.yaml with each finger's committed position LQR
  (specs/ipmc<N>-position-lqr.yaml) in the approach and the retract, and in touch, grasp, hold and
  unload each finger's force LQR (specs/ipmc<N>-force-lqr.yaml). Switches are bumpless: the incoming
  controller starts at the state whose first output is the previous applied voltage.
kind: gripper-sequence
fingers:   # per finger: its two models, and the spec of each loop whose committed controller it runs
  - name: finger1
    plants: {position: ipmc1-position, force: ipmc1-force}
    position_spec: specs/ipmc1-position-lqr.yaml
    force_spec: specs/ipmc1-force-lqr.yaml
    object_at: 0.20 mm
  - name: finger2
    plants: {position: ipmc2-position, force: ipmc2-force}
    position_spec: specs/ipmc2-position-lqr.yaml
    force_spec: specs/ipmc2-force-lqr.yaml
    object_at: 0.20 mm
  - name: finger3
    plants: {position: ipmc3-position, force: ipmc3-force}
    position_spec: specs/ipmc3-position-lqr.yaml
    force_spec: specs/ipmc3-force-lqr.yaml
    object_at: 0.15 mm
actuator: {min: -3 V, max: 3 V}
phases:
  approach_at: 2 s       # position regulated to zero before (the dissertation initialises for 18-20 s)
  # The approach reference ramps over 1 s: a position LQR steps from rest with a voltage that climbs
  # to the limit within 0.1 s, so on a step finger 3 (object at 0.15 mm) touches at 2.9 V and 1 mN, about
  # 1.1 V more, lies beyond +/-3 V; on the ramp every finger touches at 0.9-1.2 V (the PIDs of
  # gripper-pick-and-place.yaml touch at 1.0-1.6 V on the step).
  approach_ramp: 1 s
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
