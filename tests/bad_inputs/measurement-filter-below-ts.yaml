# expect: is below Ts/10 = 0.0004 s of plant 'ipmc1-position'
plant: ipmc1-position
controller:
  family: pid
  measurement_filter: {time_constant: 0.1 ms}
actuator: {min: -3 V, max: 3 V}
requirements: {overshoot_max: 20 %}
scenarios:
  - {name: s, duration: 10 s, reference: [{at: 1 s, value: 0.1 mm}]}
