# ttm-pipe: `make all` sets up .venv and runs the pipeline on every dataset in
# sample_logs/; `make test` runs the test suite, `make check` its fast part. Nothing
# here needs to be installed by hand except Python >= 3.11. `make identical` shows that
# every artefact of `make all` is byte-identical to the committed manifest of them.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
TTM    := $(BIN)/ttm-pipe
STAMP  := $(VENV)/.installed

# A dataset is a folder of sample_logs/ with an `mcap/` rendition; each of its other
# folders is the same demonstrations in another format.
DATASETS := $(patsubst sample_logs/%/mcap,%,$(wildcard sample_logs/*/mcap))
FORMATS  := $(patsubst sample_logs/%/,%,$(dir $(wildcard $(foreach d,$(DATASETS),sample_logs/$(d)/*/.))))
KEYPOINTS := $(foreach d,$(DATASETS),build/$(d)/keypoints.parquet) \
             $(foreach f,$(FORMATS),build/$(f)/keypoints.parquet)
TIMELINES := $(foreach d,$(DATASETS),build/$(d)/timeline.png)
REPORTS   := $(foreach d,$(DATASETS),build/$(d)/report/report.html)
PLANS     := $(foreach d,$(DATASETS),build/$(d)/plan.json)
BENCHMARKS := pouring muesli motor_disassembly
# Benchmarks of repeated actions (README, "Repeated actions"): CSV labels only, learned
# with --occurrences; build/<benchmark>/plain/ is the same learned without it.
REPEATS := stirring
# The noisy benchmarks (sample_logs/noisy/; README, "Label noise").
NOISY := $(patsubst sample_logs/noisy/%/truth.json,%,$(wildcard sample_logs/noisy/*/truth.json))

.PHONY: all venv lock test check lint format sample-logs figures screenshots sweep accuracy noise-ablation \
	bench evaluate evaluate-noisy validate batch fuzz fuzz-cases identical manifest clean
.DELETE_ON_ERROR:
.SECONDEXPANSION:

all: $(KEYPOINTS) $(TIMELINES) $(REPORTS) $(PLANS)

venv: $(STAMP)

# Installed at the versions of constraints.txt, on which the outputs' bytes depend.
$(STAMP): pyproject.toml constraints.txt
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11))' \
		|| { echo "ttm-pipe needs Python >= 3.11 (set PYTHON=...)" >&2; exit 2; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[dev]'
	@touch $@

# Regenerate constraints.txt: the newest versions pyproject.toml allows, installed into
# a fresh venv and frozen there (`pip freeze --exclude-editable`; its comment lines are
# kept). Run it with the oldest Python the project supports, so that the backports
# older Pythons need are pinned too; then `make test` on the new pins before committing.
LOCK_VENV := build/lock-venv
lock:
	rm -rf $(LOCK_VENV)
	$(PYTHON) -m venv $(LOCK_VENV)
	$(LOCK_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(LOCK_VENV)/bin/python -m pip install --quiet -e '.[dev]'
	{ grep '^#' constraints.txt; $(LOCK_VENV)/bin/python -m pip freeze --exclude-editable; } \
		> constraints.txt.new
	mv constraints.txt.new constraints.txt
	rm -rf $(LOCK_VENV)

# The primary rendition of a dataset (ROS 2 MCAP) gives build/<dataset>/keypoints.parquet.
$(foreach d,$(DATASETS),build/$(d)/keypoints.parquet): build/%/keypoints.parquet: \
		$(STAMP) $$(shell find sample_logs/$$*/mcap -type f)
	$(TTM) extract sample_logs/$*/mcap -o $@

# Every rendition gives build/<dataset>/<format>/keypoints.parquet.
$(foreach f,$(FORMATS),build/$(f)/keypoints.parquet): build/%/keypoints.parquet: \
		$(STAMP) $$(shell find sample_logs/$$* -type f)
	$(TTM) extract sample_logs/$* -o $@

build/%/apkm.json: build/%/keypoints.parquet
	$(TTM) fit $< -o $@$(if $(FIT_FLAGS), $(FIT_FLAGS))

$(foreach b,$(REPEATS),build/$(b)/keypoints.parquet): build/%/keypoints.parquet: \
		$(STAMP) $$(shell find sample_logs/$$*/csv -type f)
	$(TTM) extract sample_logs/$*/csv -o $@

$(foreach b,$(REPEATS),build/$(b)/apkm.json): FIT_FLAGS := --occurrences

$(foreach b,$(REPEATS),build/$(b)/plain/apkm.json): build/%/plain/apkm.json: \
		build/%/keypoints.parquet
	$(TTM) fit $< -o $@

# The truth of build/<set>/: sample_logs/<set>/truth.json; <benchmark>/plain has its
# benchmark's.
truth_of = sample_logs/$(patsubst %/plain,%,$(1))/truth.json

build/%/constraints.json: build/%/apkm.json
	$(TTM) infer $< -o $@

# Scored against the dataset's truth.json where it has one.
build/%/report/report.html: build/%/constraints.json
	$(TTM) report $< -o $(@D) $(if $(wildcard $(call truth_of,$*)),--truth $(call truth_of,$*))

# The plan of all actions, also as MCAP (to view in Foxglove, or extract) and a picture.
build/%/plan.json: build/%/constraints.json
	$(TTM) plan $< -o $@ --mcap build/$*/plan.mcap --timeline build/$*/plan.png

# Both methods on every benchmark, clean and noisy, with all its demonstrations, at the
# defaults, scored against its truth: the `report:` lines of the README's accuracy tables;
# the benchmarks of repeated actions with --occurrences and without (plain/).
ACCURACY_SETS = $(BENCHMARKS) $(addprefix noisy/,$(NOISY))
accuracy: $$(foreach d,$$(ACCURACY_SETS) $$(REPEATS) $$(addsuffix /plain,$$(REPEATS)),\
		build/$$(d)/report/report.html build/$$(d)/symbolic/report/report.html)

build/%/symbolic/constraints.json: build/%/apkm.json
	$(TTM) infer $< -o $@ --method symbolic

build/%/symbolic/report/report.html: build/%/symbolic/constraints.json
	$(TTM) report $< -o $(@D) --truth $(call truth_of,$*)

# Cross-validation without a truth (README, "Validate"): 5 folds by demonstration, with
# the learning curve, on every benchmark, clean and noisy, at the defaults.
validate: $$(foreach b,$$(ACCURACY_SETS) $$(REPEATS),build/$$(b)/validation/report.html)

# The benchmarks with repeated actions are validated as they are fitted: --occurrences.
$(foreach b,$(REPEATS),build/$(b)/validation/report.html): VALIDATE_FLAGS := --occurrences

build/%/validation/report.html: build/%/keypoints.parquet
	$(TTM) validate $< -o $(@D) $(VALIDATE_FLAGS)

# A dataset of several tasks in the KIT layout (build/kit/task_<spec>/bimacs/demo_n.json,
# label files only, as a real dataset folder holds), made by synth from three bundled
# specs, and one batch run over it (README, "Batch"): a model per task and an index.
KIT_TASKS := pouring muesli stirring

build/kit/task_%/bimacs: $(STAMP) sample_logs/%/spec.toml
	rm -rf $@ build/kit-staging/task_$*
	$(TTM) synth sample_logs/$*/spec.toml -o build/kit-staging/task_$* --format bimacs
	mkdir -p $(@D) && mv build/kit-staging/task_$*/bimacs $@

build/batch/index.html: $(foreach t,$(KIT_TASKS),build/kit/task_$(t)/bimacs)
	$(TTM) batch build/kit -o $(@D) --occurrences

batch: build/batch/index.html

build/%/timeline.png: build/%/keypoints.parquet
	$(TTM) timeline $< -o $@ --count 3 --title "$*: the first 3 demonstrations"

# Byte for byte the same results (a refactor that changes none): `make identical`
# rebuilds every artefact of `make all` and compares each with its SHA-256 in
# $(MANIFEST), printing identical, different, missing or new per file and failing
# unless all are identical (tools/identical.py). make's timestamps know nothing of the
# code, so both targets rebuild with -B (the venv left alone) and count only the files
# written after the marker $(SINCE). `make manifest` rewrites the manifest from a fresh
# build and keeps it only if a second fresh build matches it. Each build: 2 minutes.
MANIFEST := tests/data/artefacts.sha256
SINCE    := build/.identical-since
# numpy picks its loops by CPU (exp, log and sums differ in the last bits between AVX2
# and AVX-512), OpenBLAS its kernels: both targets cap them at AVX2 (x86-64-v3, every
# x86 server since 2013) so that one manifest serves the machines we build on.
PORTABLE  = NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL AVX512_SPR" OPENBLAS_CORETYPE=Haswell
IDENTICAL = $(PORTABLE) $(BIN)/python tools/identical.py

identical: $(STAMP)
	mkdir -p build && touch $(SINCE)
	$(PORTABLE) $(MAKE) -B -o $(STAMP) all
	$(IDENTICAL) check --manifest $(MANIFEST) --since $(SINCE)

manifest: $(STAMP)
	mkdir -p build && touch $(SINCE)
	$(PORTABLE) $(MAKE) -B -o $(STAMP) all
	$(IDENTICAL) write --manifest build/artefacts.sha256.new --since $(SINCE)
	touch $(SINCE)
	$(PORTABLE) $(MAKE) -B -o $(STAMP) all
	$(IDENTICAL) check --manifest build/artefacts.sha256.new --since $(SINCE)
	mv build/artefacts.sha256.new $(MANIFEST)

# One test process per core (pytest-xdist), each test file whole in one of them, so that
# a module's fixtures are built once: the whole suite in 6 min 12 s on 2 cores where one
# process took 9 min 20 s (the same slow machine, load below 1, commit 5ac8e93).
# `pytest tests/...` alone still runs in one process.
PYTEST := $(BIN)/python -m pytest -q -n auto --dist loadfile

test: $(STAMP)
	$(PYTEST)

# The inner loop: the suite less the tests marked slow, fuzz, faults and cluster
# (pyproject.toml, [tool.pytest.ini_options] markers).
check: $(STAMP)
	$(PYTEST) -m "not slow and not fuzz and not faults and not cluster"

lint: $(STAMP)
	$(BIN)/ruff check pipeline tests sample_logs bench fuzz tools
	$(BIN)/ruff format --check pipeline tests sample_logs bench fuzz tools
	$(BIN)/mypy
	$(BIN)/lint-imports

format: $(STAMP)
	$(BIN)/ruff format pipeline tests sample_logs bench fuzz tools
	$(BIN)/ruff check --fix pipeline tests sample_logs bench fuzz tools

# Regenerate sample_logs/ with the real writer libraries and `ttm-pipe synth`
# (deterministic).
sample-logs: $(STAMP)
	$(BIN)/python sample_logs/generate.py

# The threshold sweep that chooses the default tau (README, "Infer"), on the clean and
# the noisy benchmarks together.
sweep: $$(foreach b,$$(ACCURACY_SETS),build/$$(b)/apkm.json)
	$(TTM) sweep $(foreach b,$(ACCURACY_SETS),build/$(b)/apkm.json) \
		$(foreach b,$(ACCURACY_SETS),--truth sample_logs/$(b)/truth.json) \
		--taus 0.5:0.99:0.01 -o build/sweep

# What each change of the learner does under label noise (bench/noise_ablation.py): the
# paper's degrees and subtasks against ours, on every benchmark, clean and noisy.
noise-ablation: $$(foreach b,$$(ACCURACY_SETS),build/$$(b)/apkm.json)
	$(BIN)/python bench/noise_ablation.py

# The performance benchmark (bench/bench.py): fits, learning steps, fit quality and
# memory, measured side by side; the report on stdout, its figures in build/bench/bench.json.
# BENCH_QUICK=1 shrinks it to iterate on; BENCH_FULL=1 runs the scikit-learn reference of
# the learning scenario at every step instead of every 10th (about 30 minutes more).
# Its quality corpus (c) reads the noisy benchmarks and stirring too (bench/quality.py).
bench: $(STAMP) $(foreach b,$(BENCHMARKS) $(REPEATS),build/$(b)/keypoints.parquet) \
		$(foreach n,$(NOISY),build/noisy/$(n)/keypoints.parquet)
	$(BIN)/python bench/bench.py

# Long coverage-guided fuzz runs of extract and of the JSON artefacts and task specs
# (README, "Reliability"), FUZZ_SECONDS each; needs the fuzz extra (atheris). Crashes go
# to build/fuzz/crashes/.
FUZZ_SECONDS ?= 300
FUZZ_FLAGS = -max_total_time=$(FUZZ_SECONDS) -timeout=30 -artifact_prefix=build/fuzz/crashes/
fuzz: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[fuzz]'
	mkdir -p build/fuzz/crashes build/fuzz/corpus/extract build/fuzz/corpus/artefacts
	$(BIN)/python fuzz/fuzz_extract.py $(FUZZ_FLAGS) build/fuzz/corpus/extract
	$(BIN)/python fuzz/fuzz_artefacts.py $(FUZZ_FLAGS) build/fuzz/corpus/artefacts

# The hypothesis fuzz suite with 40 times the cases of the test run, randomised: the
# figures of build/fuzz/summary.json that the README quotes (about 13 minutes).
fuzz-cases: $(STAMP)
	HYPOTHESIS_PROFILE=fuzz $(BIN)/python -m pytest -q tests/fuzz

# The paper's evaluation (README, "Reproducing the paper"): 100 learning scenarios of
# 100 demonstrations on the motor benchmark, 100 of 60 (all its demonstrations, in
# random orders) on muesli, both methods; then one report comparing them. An
# interrupted run resumes where it stopped.
EVALUATION := build/evaluation
evaluate: $(EVALUATION)/report.html

$(EVALUATION)/motor_disassembly/evaluation.parquet: build/motor_disassembly/keypoints.parquet
	$(TTM) evaluate $< --truth sample_logs/motor_disassembly/truth.json -o $(@D) \
		--scenarios 100 --demos 100

$(EVALUATION)/muesli/evaluation.parquet: build/muesli/keypoints.parquet
	$(TTM) evaluate $< --truth sample_logs/muesli/truth.json -o $(@D) \
		--scenarios 100 --demos 60

# The noisy benchmarks (sample_logs/noisy/, annotation noise of boundary sigma 0.05 ..
# 0.3 s): NOISY_SCENARIOS learning scenarios each, of 100 demonstrations (all of them
# where there are fewer), both methods. Their report holds the noise sweep.
NOISY_SCENARIOS ?= 10
NOISY_EVALUATIONS := $(foreach n,$(NOISY),$(EVALUATION)/noisy/$(n)/evaluation.parquet)

build/noisy/%/keypoints.parquet: $(STAMP) $$(shell find sample_logs/noisy/$$* -type f)
	$(TTM) extract sample_logs/noisy/$*/csv -o $@

$(EVALUATION)/noisy/%/evaluation.parquet: build/noisy/%/keypoints.parquet
	$(TTM) evaluate $< --truth sample_logs/noisy/$*/truth.json -o $(@D) \
		--scenarios $(NOISY_SCENARIOS)

$(EVALUATION)/noisy/report.html: $(NOISY_EVALUATIONS)
	$(TTM) evaluation-report $(foreach n,$(NOISY),$(EVALUATION)/noisy/$(n)) -o $(@D)
	mkdir -p sample_logs/figures
	cp $(@D)/noise_sweep.png sample_logs/figures/noise_sweep.png
	cp $(@D)/noise_sweep.csv sample_logs/figures/noise_sweep.csv
	cp $(@D)/comparison.csv sample_logs/figures/noise_comparison.csv

evaluate-noisy: $(EVALUATION)/noisy/report.html

$(EVALUATION)/report.html: $(EVALUATION)/motor_disassembly/evaluation.parquet \
		$(EVALUATION)/muesli/evaluation.parquet $(EVALUATION)/noisy/report.html
	$(TTM) evaluation-report $(EVALUATION)/motor_disassembly $(EVALUATION)/muesli -o $(EVALUATION)
	mkdir -p sample_logs/figures
	cp $(EVALUATION)/correct_scenarios.png sample_logs/figures/evaluation_correct_scenarios.png
	$(foreach d,motor_disassembly muesli,cp $(EVALUATION)/learning_curve_$(d).png \
		sample_logs/figures/evaluation_$(d).png &&) true
	cp $(EVALUATION)/summary.csv sample_logs/figures/evaluation_summary.csv
	cp $(EVALUATION)/comparison.csv sample_logs/figures/evaluation_comparison.csv

# The pictures the README shows, from the bundled benchmarks.
figures: $(foreach b,$(BENCHMARKS),build/$(b)/keypoints.parquet) sweep \
		$(foreach b,$(BENCHMARKS),build/$(b)/report/report.html)
	mkdir -p sample_logs/figures
	cp build/sweep/sweep.png sample_logs/figures/tau_sweep.png
	cp build/pouring/report/gmm_hold_cup__pour_milk.png sample_logs/figures/gmm_pouring.png
	cp build/muesli/report/graph.png sample_logs/figures/graph_muesli.png
	cp build/muesli/report/matrix.png sample_logs/figures/matrix_muesli.png
	$(foreach b,$(BENCHMARKS),cp build/$(b)/report/plan.png sample_logs/figures/plan_$(b).png &&) true
	$(foreach b,$(BENCHMARKS),$(TTM) timeline build/$(b)/keypoints.parquet \
		-o sample_logs/figures/timeline_$(b).png --count 3 \
		--title "$(b): 3 synthetic demonstrations" &&) true

# Each benchmark's report opened in headless Chromium (tests/pages/browser.py): every
# picture loaded, nothing wider than a 1280 px window, the whole page saved as
# build/<benchmark>/report/screenshot.png. Needs Debian's chromium and chromium-driver
# (.ci/run installs them).
screenshots: $(foreach b,$(BENCHMARKS),build/$(b)/report/screenshot.png)

build/%/report/screenshot.png: build/%/report/report.html
	$(BIN)/python tests/pages/browser.py $<

clean:
	rm -rf build
.SECONDARY:
