# expect: plant no-band states no identified_band_hz
plant: plants/no-band.yaml
controller: {family: pid}
actuator: {min: -3 V, max: 3 V}
requirements:
  overshoot_max: 20 %
  unmodelled_dynamics: {in_band: 20 %, beyond: 200 %, from: 2}
scenarios:
  - {name: s, duration: 10 s, reference: [{at: 1 s, value: 0.1 mm}]}
