# expect: form tustin with a measurement_filter needs derivative: false
plant: ipmc1-position
controller: {family: pid, form: tustin, measurement_filter: true}
actuator: {min: -3 V, max: 3 V}
requirements: {overshoot_max: 20 %}
scenarios:
  - {name: s, duration: 10 s, reference: [{at: 1 s, value: 0.1 mm}]}
