# IPMC finger 1 with a plastic spoon tip, re-identified for the pick-hold-drop demonstration.
name: ipmc1-position-spoon
description: IPMC finger 1 with spoon tip, voltage to tip position
quantity: position
input_unit: V
output_unit: mm   # ASSUMED: (6-4) states no unit; the reasoning is in the notes
output_unit_assumed: true
sample_time: 0.004
identified_band_hz: [0.01, 1.0]   # chirp 0.01-1 Hz, 1 V (line 1198)
published:
  tf:
    num: [385, -1205, 1258, -437.6]
    den: [1, -2.076, 1.702, -0.5304, 0.04236]
    source: "eq. (6-4), G_1p(z), line 1193"
use: tf
use_reason: "Only the transfer function is published."
provenance: "Yun (2006), Section 6.3, eq. (6-4); integral controller C_1p of (6-5)"
notes:
  - >-
    Output unit: ASSUMED mm, not stated by the text (K. S. Yun, dissertation, Texas A&M, 2006,
    eq. (6-4)). For mm: the tip is measured by the same laser sensor as in Chapter 4, whose
    output is 1 V per mm (Sections 3.1.1 and 5.2.2), and every other position model of the
    dissertation is in mm. Not um: a DC gain of 2.9 um/V under the 1 V identification chirp
    would move the tip less than the sensor's 10 um noise std, and no model could then match
    88.49 % of the measured output. Against mm: DC gain 2.9 per V is ten times the 0.29 mm/V
    of the same finger without the spoon (eq. (4-22)), and a spoon adds mass, not static
    compliance. That comparison is weak, though: the numerator coefficients nearly cancel at
    z = 1 (they sum to 0.40), so the printed four digits do not fix the gain - within half a
    unit of each printed digit the DC gain ranges over about -2.0 to 8.0 (5-95 %), which
    includes 0.29. The controllers of (6-5) do not decide either: they were designed on these
    models, and C(z) G(z) is the same in any output unit. So the text does not decide.
  - >-
    Consequence for specs: a verdict that depends on the output unit (a reference, tracking
    error or noise given in mm, and through the saturation every voltage and step metric of
    such a reference) holds only under the assumption. The spoon specs and the pick-hold-drop
    sequence therefore give every reference as the position a steady voltage holds (DC gain
    times the voltage, a bare number in the output unit), which makes their verdicts
    independent of the unit; only the labels "mm" rest on it.
  - "In-band gain |G| = 2.90, 2.97, 3.17 per V at 0.01, 0.5, 1 Hz; the resonance at 22.3 Hz lies far outside the identified band."
  - >-
    With C_1p of (6-5) the loop is stable (max |pole| 0.9954); |L| crosses 1 at 0.187 Hz
    (PM 90.7 deg), 15.0 Hz (-60.2 deg) and 44.7 Hz (60.07 deg): the published 60 deg is the
    44.7 Hz crossover, far outside the band; Ms 2.33 at 61 Hz.
