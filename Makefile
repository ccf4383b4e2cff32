# Two commands set everything up: `make compile` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
SYNTH  := $(VENV)/bin/synth
SPECS  := $(wildcard specs/*.yaml)
SEQS   := $(wildcard sequences/*.yaml)

.PHONY: compile test verify bench clean constraints tradeoff

# constraints.txt pins every package to the version the suite was last run with (reproducible installs)
$(VENV)/.installed: pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade -c constraints.txt pip
	$(PY) -m pip install -q -c constraints.txt -e '.[test]'
	touch $@

compile: $(VENV)/.installed
ifeq ($(strip $(SPECS)),)
	@echo "no specs in specs/ to compile"
else
	$(SYNTH) compile $(SPECS) --out build --jobs 2
endif
ifneq ($(strip $(SEQS)),)
	$(SYNTH) sequence $(SEQS) --out build
endif

verify: $(VENV)/.installed
	$(SYNTH) verify $(SPECS)

test: $(VENV)/.installed
	$(PY) -m pytest -q -n 2 --dist loadfile

clean:
	rm -rf build .pytest_cache

# after a deliberate upgrade: record the versions now installed (then run make test and commit both)
constraints: $(VENV)/.installed
	{ sed -n '1,2p' constraints.txt; $(PY) -m pip freeze --all --exclude-editable | grep -v '^#\|^setuptools=='; } > constraints.txt.new
	mv constraints.txt.new constraints.txt

# the price of robustness: each finger's nominal PID, worst settling (and the gain +/-20 % yield) against Ms,
# in build/tradeoff/; the -robust specs' reports link their finger's curve
FINGER_PIDS := $(foreach n,1 2 3,specs/ipmc$(n)-position-pid.yaml specs/ipmc$(n)-force-pid.yaml)
tradeoff: $(VENV)/.installed
	for s in $(FINGER_PIDS); do \
		$(SYNTH) tradeoff $$s --vary peak_sensitivity_max --from 1.2 --to 3 --points 8 --out build/tradeoff --jobs 2 \
			|| exit 1; done

bench: $(VENV)/.installed
	$(PY) benchmarks/run.py 5
