# expect: measurement_filter time_constant must be in (0, 10] s
plant: ipmc1-position
controller:
  family: pid
  measurement_filter: {time_constant: 0 s}
actuator: {min: -3 V, max: 3 V}
requirements: {overshoot_max: 20 %}
scenarios:
  - {name: s, duration: 10 s, reference: [{at: 1 s, value: 0.1 mm}]}
