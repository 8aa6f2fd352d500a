# The two commands of the README:
#   make run    the default experiment end to end (installs what is missing first)
#   make test   the test suite (installs what is missing first)
# Always Debian's interpreter: YADE lives there, the python3 first on PATH may not see it.
PY      := /usr/bin/python3
SCENE   ?= experiments/scenes/reference.toml
OUT     ?= results/reference

.PHONY: setup run test

setup:
	@bash tools/setup.sh

run: setup
	OMP_NUM_THREADS=1 $(PY) experiments/deposit.py --scene $(SCENE) --out $(OUT)

# Two pytest workers (pytest-xdist), one per core of the 2-core CI machine; a test file's tests
# stay on one worker (--dist loadfile), so a module's fixture (a bed deposited once) runs once.
# Tests marked serial (mpirun, yade-batch -j 2, two threads: they want both cores) run after,
# on their own.
TEST_WORKERS ?= 2
PYTEST  := OMP_NUM_THREADS=1 $(PY) -m pytest -q -p no:cacheprovider

test: setup
	$(PYTEST) -n $(TEST_WORKERS) --dist loadfile -m "not serial" tests
	$(PYTEST) -m serial tests
