# The two entry points of the README. Both install what is missing first.
#   make demo   set up, build, and run the main job
#   make test   set up, build, and run every test (what CI runs)
PRESET ?= release
BUILD  := build/$(PRESET)
FUZZ_SECONDS ?= 30
STRATA := $(BUILD)/apps/strata

.PHONY: setup build demo test unit fuzz bench clean

setup:
	./scripts/setup

build: setup
	cmake --preset $(PRESET) -DSTRATA_WERROR=ON
	cmake --build --preset $(PRESET)

# Until ingest and serve exist, the demo simulates the reference survey and summarizes it.
demo: build
	@test -f demo-data/bejanca/survey.slog || \
	  $(STRATA) simulate --scenario bejanca --out demo-data/bejanca
	$(STRATA) log info demo-data/bejanca/survey.slog

unit: build
	ctest --preset $(PRESET) -j2

fuzz: setup
	tests/fuzz/run.sh $(FUZZ_SECONDS)

# Fuzzers first, so that ctest's summary closes the output.
test: build
	tests/fuzz/run.sh $(FUZZ_SECONDS)
	ctest --preset $(PRESET) -j2

bench: build
	$(BUILD)/bench/log_bench

clean:
	rm -rf build
