# expect: takes no form
plant: ipmc1-position
controller: {family: pid}
actuator: {min: -3 V, max: 3 V}
requirements: {overshoot_max: 20 %}
scenarios:
  - name: s
    duration: 5 s
    reference: [{at: 1 s, value: 0.1 mm}]
uncertainty:
  - {perturb: gain, amount: 20 %, samples: 10, form: zpk}
