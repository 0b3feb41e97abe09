# BELT in Rust. The two commands: `make demo` (the main job) and `make test` (all checks).
CARGO ?= cargo
SEEDS ?= 50

.PHONY: setup setup-test build test demo bench models eval fmt

# Idempotent: installs MuJoCo 3.17.0's library from the PyPI wheel into third_party/mujoco.
setup:
	@bash scripts/setup-mujoco.sh

# For the tests only: pyarrow (their independent Parquet reader) into third_party/python.
setup-test: setup
	@bash scripts/setup-pyarrow.sh

build: setup
	$(CARGO) build --release --workspace

# Format check, lints as errors, the API docs with broken links as errors, then every test
# (release: the planner tests plan thousands of nodes and the physics tests step MuJoCo;
# optimised they run in seconds).
test: setup-test
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --workspace --all-targets -- -D warnings
	RUSTDOCFLAGS="-D warnings" $(CARGO) doc --workspace --no-deps
	$(CARGO) test --workspace --release

# The main job (a few minutes on 2 cores, committed models, no training):
#  1. BELT on the known-answer point maze, all three selectors over $(SEEDS) seeds;
#  2. the paper's example chain executed by the scripted skills in MuJoCo (the environment);
#  3. BELT with the learned task model plans that chain from a seeded start, the plan is executed
#     9 times by the policy in MuJoCo, pictures of the plan and of the first execution;
#  4. Table 1 rows for BELT-task and the Chain-LMP oracle on $(DEMO_CHAINS) Chain-4 chains.
DEMO_CHAIN ?= open_drawer,push_red,close_drawer,rotate_left
DEMO_CHAINS ?= 10
demo: setup
	@# Two builds: with --example, cargo builds only the examples of the packages named, so
	@# `-p belt` on the same line would not build the belt binary.
	$(CARGO) build --release -p belt
	$(CARGO) build --release -p belt-core --example point_maze
	@echo "== BELT on the point maze: light lamps A, B, C, D in order; door d02 opens only after the switch S."
	@for sel in tdc l2 uniform; do ./target/release/examples/point_maze --seeds $(SEEDS) --selector $$sel; done
	@echo "== The playground: the chain executed by the scripted skills, judged by the chain detector."
	./target/release/belt skills run --chain $(DEMO_CHAIN) --seed 2 --frames out/demo/skills
	@echo "== BELT + task model on the playground (2500 samples, T in {32,64,96}, TDC cutoff 64)."
	./target/release/belt plan --chain $(DEMO_CHAIN) --start 2 --model task --seed 0 --out out/demo/plan.json --frames out/demo/plan
	./target/release/belt execute out/demo/plan.json --replays 9 --seed 0 --frames out/demo/execution
	@echo "== Table 1 rows on $(DEMO_CHAINS) Chain-4 chains (results resume from out/demo/eval-<models>.jsonl)."
	@# One results file per set of committed models: a rerun resumes, new models start afresh.
	m=$$(cat models/*/*.safetensors models/*/*.json models/goals.json | sha256sum | cut -c1-12); \
	./target/release/belt eval --methods belt-task,chain-lmp --chains $(DEMO_CHAINS) --seed 1 --out out/demo/eval-$$m.jsonl && \
	./target/release/belt report out/demo/eval-$$m.jsonl --out out/demo/report | sed '/^## Table 2/,$$d'
	@echo "pictures: out/demo/skills/, out/demo/plan/ (planned states), out/demo/execution/ (first execution)"

# Regenerate every default model from fixed seeds (scripts/make-models.sh; ~3 h on 2 cores);
# an interrupted training resumes.
models: setup
	bash scripts/make-models.sh

# The Chain-4 evaluation of docs/results.md (scripts/eval-paper.sh; about an hour on 2 cores).
eval: setup
	bash scripts/eval-paper.sh

bench: setup
	$(CARGO) bench -p belt-core
	$(CARGO) bench -p belt-playground
	$(CARGO) bench -p belt-learn
	$(CARGO) bench -p belt-eval

fmt:
	$(CARGO) fmt --all
