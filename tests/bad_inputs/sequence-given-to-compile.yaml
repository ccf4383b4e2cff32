# expect: is a gripper sequence, not a spec
kind: gripper-sequence
fingers: []
