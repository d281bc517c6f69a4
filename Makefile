# Two commands from a machine with only python3:  make demo   and   make test
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
# torch==2.13.0 is the CPU wheel on this machine's disk; an unpinned torch pulls a multi-GB CUDA build.
# It is installed first, so the extras (rl-zoo3, sb3-contrib need torch>=2.3) keep it.
TORCH ?= torch==2.13.0

.PHONY: demo test install bench throughput leaderboard zoo clean

$(BIN)/.installed: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip >/dev/null
	$(BIN)/pip install -q "$(TORCH)"
	$(BIN)/pip install -q -e ".[rl,zoo,plot,dev,stats,ray,bounds]"
	touch $@

install: $(BIN)/.installed

demo: install
	$(BIN)/python -m benchmarks.run --suite thesis --out results/thesis

test: install
	$(BIN)/python -m pytest -n 2 --dist loadgroup tests

bench: demo

# the zoo (agents/zoo/<Env>/<algo>/seed<k>) against the thesis controllers and the bound
leaderboard: install
	$(BIN)/python -m benchmarks.leaderboard --out results/leaderboard

# train every zoo agent again from its recorded recipe into runs/zoo/ (hours; --out agents/zoo replaces the zoo)
zoo: install
	OMP_NUM_THREADS=1 nice -n 10 $(BIN)/python -m agents.zoo retrain --out runs/zoo

throughput: install
	$(BIN)/python -m benchmarks.throughput

clean:
	rm -rf $(VENV) results
