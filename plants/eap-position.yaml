# EAP strip, tip position, third-order ARMAX model; the printed tf has direct feedthrough.
name: eap-position
description: EAP strip (25.18 x 4.24 x 0.18 mm), voltage to tip position
quantity: position
input_unit: V
output_unit: mm
sample_time: 0.004
identified_band_hz: [0.01, 1.0]   # chirp 0.01-1 Hz for 30 s (Section 4.2.1)
published:
  tf:
    num: [0.02752, -0.05163, 0.0242, 0]
    den: [1, -0.9644, -0.9194, 0.8845]
    source: "eq. (4-17), P(z), line 544"
  armax:
    A: [1, -1.995, -1.034, -0.03881]
    B: [0.0204, -0.03732, -0.017]
    C: [1, -1.487, 0.5119, -0.06948]
    nk: 0
    source: "eq. (4-16), line 540"
use: tf
use_reason: >-
  (4-17) is the form the dissertation's controller design uses: Table 5-1 cancels its poles
  p_d1 = -0.9583 and p_d2 = 0.9279. The ARMAX polynomials (4-16) give a different, unstable
  B/A and cannot be the model behind Chapter V.
provenance: "Yun (2006), Section 4.2.1, eqs. (4-16) and (4-17); PID of Table 5-1 (60 deg at 0.171 Hz)"
notes:
  - "(4-16) and (4-17) disagree: B(q)/A(q) of (4-16) is not (4-17); see the consistency checks."
  - "Numerator and denominator have equal degree: direct feedthrough 0.02752 mm/V, so the loop with a PID is algebraic."
