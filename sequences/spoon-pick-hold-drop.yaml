# The spoon-tipped gripper picks, holds and drops a 0.2 g lead mass (Section 6.3, Figs. 6-14 to 6-16):
# position control only, each finger under its committed spoon PID (specs/ipmc*-position-spoon-pid.yaml).
description: >-
  After Fig. 6-14 (K. S. Yun, dissertation, Texas A&M, 2006): the gripper regulates every tip
  to zero for the first 20 s, steps at 20 s (approach and grasp), holds from 20 s to 40 s and
  steps back at 40 s to release; the run ends at 60 s. Position control only: the spoon fingers
  have no identified force model, and the object is not modelled (the tips move freely).
  Finger 3 runs on the sign-flip variant of its model (ipmc3-position-spoon-signfix), as its spec does.
kind: position-sequence
assumptions:
  - >-
    Step size: the text gives none (Fig. 6-14 shows the motion, not its size). Each finger steps to
    the position its model holds at a steady 1 V (DC gain x 1 V: 2.899, 4.124 and 8.850 in the
    output unit), the amplitude of the chirp the spoon models were identified with (Section 6.3),
    so the step stays inside the range the models were fitted over and no finger needs more than
    1 V to hold it; the spoon specs verify the same step from rest.
  - >-
    Output unit: eq. (6-4) states none; the plant files assume mm. No verdict here depends on it:
    the steps are defined by a voltage and every error limit is a percentage of the step.
fingers:
  - {name: finger1, position_spec: specs/ipmc1-position-spoon-pid.yaml}
  - {name: finger2, position_spec: specs/ipmc2-position-spoon-pid.yaml}
  - {name: finger3, position_spec: specs/ipmc3-position-spoon-pid.yaml}
actuator: {min: -3 V, max: 3 V}
phases:
  grasp_at: 20 s             # initialised (regulated to zero) for the first 20 s (Fig. 6-14)
  grasp_hold_voltage: 1 V    # the step: the position a steady 1 V holds (see assumptions)
  release_at: 40 s           # grasped from 20 s to 40 s, then the last step releases (Fig. 6-16)
  release_hold_voltage: 0 V  # back to the initial position
  duration: 60 s
requirements:
  initial_error_max: 5 %     # ours: |y| within the settling band of the step while regulated to zero
  # Section 5.3's step requirements, and the specs' bound on the wrong-way move (ours), on both steps
  grasp: {overshoot_max: 20 %, undershoot_max: 25 %, rise_time_max: 2.5 s, settling_time_max: 7.5 s, settling_band: 5 %}
  hold_error_max: 5 %        # the object is not dropped: within the band from the grasp's settling to 40 s
  release: {overshoot_max: 20 %, undershoot_max: 25 %, rise_time_max: 2.5 s, settling_time_max: 7.5 s, settling_band: 5 %}
