# expect: input_noise_rms_max needs the scenario's noise_std
plant: ipmc1-position
controller: {family: pid}
actuator: {min: -3 V, max: 3 V}
requirements: {overshoot_max: 20 %}
scenarios:
  - name: s
    duration: 10 s
    reference: [{at: 1 s, value: 0.1 mm}]
    requirements: {input_noise_rms_max: 0.1 V}
