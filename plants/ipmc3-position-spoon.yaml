# IPMC finger 3 with a plastic spoon tip, re-identified for the pick-hold-drop demonstration.
# As printed. The sign-flip hypothesis is the separate plant ipmc3-position-spoon-signfix.
name: ipmc3-position-spoon
description: IPMC finger 3 with spoon tip, voltage to tip position
quantity: position
input_unit: V
output_unit: mm   # ASSUMED: (6-4) states no unit; see the notes of ipmc1-position-spoon
output_unit_assumed: true
sample_time: 0.004
identified_band_hz: [0.01, 1.0]
published:
  tf:
    num: [451.1, -1340, 1327, 437.8]
    den: [1, -1.045, -0.2556, 0.8711, -0.5366]
    source: "eq. (6-4), G_3p(z), line 1195"
use: tf
use_reason: "Only the transfer function is published; it is used as printed, not corrected."
provenance: "Yun (2006), Section 6.3, eq. (6-4); integral controller C_3p of (6-5)"
notes:
  - "Suspected sign error: the constant term +437.8 breaks the pattern of fingers 1 and 2 (-437.6, +89.17 after a sign flip of the whole numerator). As printed the DC gain is about 2.6e4; with -437.8 it would be about 8.8. Not corrected here: the variant ipmc3-position-spoon-signfix holds the flipped model, with the evidence for and against."
  - >-
    With C_3p of (6-5) as printed the closed loop is UNSTABLE (max |pole| 1.551): |L| crosses 1
    at 71.3 Hz (PM 11.2 deg) and 115.8 Hz (-84.9 deg), Ms 8.0, yet the dissertation ran the
    pick-hold-drop demonstration with C_3p. Designs for finger 3 use the variant.
  - >-
    Output unit: ASSUMED mm, not stated by the text (K. S. Yun, dissertation, Texas A&M, 2006,
    eq. (6-4)); the evidence is in the notes of ipmc1-position-spoon.
