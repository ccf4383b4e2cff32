# expect: does not match the nominal plant
plants: [ipmc1-position, ipmc1-force]
controller: {family: pid}
actuator: {min: -3 V, max: 3 V}
requirements: {overshoot_max: 20 %}
scenarios:
  - name: s
    duration: 5 s
    reference: [{at: 1 s, value: 0.1 mm}]
