# expect: must be a YAML mapping
- just
- a list
