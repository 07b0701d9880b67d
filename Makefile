# cbefore developer tasks. `make help` lists them; CI (.ci/run) calls `make ci`.
.DEFAULT_GOAL := help
PY ?= python3
export MAVLINK20 := 1

help: ## list targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk -F ':.*## ' '{printf "  %-12s %s\n", $$1, $$2}'

install: ## build the Rust extension and install cbefore with test/dev extras (editable)
	$(PY) -m pip install -e '.[dev]'

test-py: ## Python tests
	$(PY) -m pytest -q

test-rust: ## Rust tests (workspace), no_std build of the core, benches compiled in test mode
	cargo test --workspace
	cargo build -p cbefore-core --no-default-features
	cargo bench -p cbefore-core --no-run

test: test-rust test-py ## all tests

lint: ## rustfmt, clippy, ruff, mypy, stub check
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets -- -D warnings
	$(PY) -m ruff check python tests benches
	$(PY) -m ruff format --check python tests benches
	$(PY) -m mypy
	$(PY) -m mypy.stubtest cbefore._core --allowlist .ci/stubtest-allowlist.txt

bench: ## criterion benches of the core, Python vs plain numpy, replay speed, daemon latency
	cargo bench -p cbefore-core --bench monitor
	$(PY) benches/bench_python.py
	$(PY) benches/bench_replay.py --minutes 2
	$(PY) benches/bench_latency.py --flights 2

fuzz-smoke: ## build the cargo-fuzz targets and run each briefly (CI); longer: scripts/fuzz.sh 600
	command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked
	scripts/fuzz.sh 10

reference-result: ## regenerate docs/results (simulated data set, calibration, evaluation; minutes)
	$(PY) benches/reference_result.py --jobs 2

ci: install lint test fuzz-smoke ## what CI runs

.PHONY: help install test-py test-rust test lint bench fuzz-smoke reference-result ci
