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

demo: build
	@mkdir -p demo-data
	$(STRATA) log sample --seconds 60 --out demo-data/sample.slog
	$(STRATA) log info demo-data/sample.slog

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
