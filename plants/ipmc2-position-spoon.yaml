# IPMC finger 2 with a plastic spoon tip, re-identified for the pick-hold-drop demonstration.
name: ipmc2-position-spoon
description: IPMC finger 2 with spoon tip, voltage to tip position
quantity: position
input_unit: V
output_unit: mm   # ASSUMED: (6-4) states no unit; see the notes of ipmc1-position-spoon
output_unit_assumed: true
sample_time: 0.004
identified_band_hz: [0.01, 1.0]
published:
  tf:
    num: [-90.53, 270.1, -268.7, 89.17]
    den: [1, -2.202, 1.994, -0.9434, 0.1611]
    source: "eq. (6-4), G_2p(z), line 1194"
use: tf
use_reason: "Only the transfer function is published."
provenance: "Yun (2006), Section 6.3, eq. (6-4); integral controller C_2p of (6-5)"
notes:
  - >-
    Output unit: ASSUMED mm, not stated by the text (K. S. Yun, dissertation, Texas A&M, 2006,
    eq. (6-4)); the evidence is in the notes of ipmc1-position-spoon. Here the DC gain is 4.1
    per V (15 times the 0.27 mm/V of eq. (4-22)); the numerator sums to 0.04 and the
    denominator to 0.0097, so within half a unit of the printed digits the DC gain ranges over
    about -2.9 to 11.3 (5-95 %). The spoon specs and the sequence give every reference as the
    position a steady voltage holds, so their verdicts do not depend on the unit.
  - "The leading numerator coefficient is negative where finger 1's is positive, yet the DC gain is positive (+4.12): the zeros (1.067, 0.958 +/- 0.070j) sit near z = 1 like finger 1's."
  - >-
    With C_2p of (6-5) the loop is stable (max |pole| 0.9889) with one gain crossover, at
    0.469 Hz, PM 60.01 deg; Ms 2.04 at 25.9 Hz.
