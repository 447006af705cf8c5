# The two entry points of the README. Both install what is missing first.
#   make demo   set up, build, and run the main job
#   make test   set up, build, and run every test (what CI runs)
PRESET ?= release
BUILD  := build/$(PRESET)
FUZZ_SECONDS ?= 30
STRATA := $(BUILD)/apps/strata

.PHONY: setup configure web build build-demo demo layers test unit fuzz sanitize sanitize-all bench clean

setup:
	./scripts/setup

configure: setup
	cmake --preset $(PRESET) -DSTRATA_WERROR=ON

web: setup
	@if [ -f clients/web/package-lock.json ]; then (cd clients/web && npm run build); fi

# Everything: the libraries, the `strata` binary, every test and benchmark.
build: configure web
	cmake --build --preset $(PRESET)

# What the demo runs and nothing more: the `strata` binary and the web app.
build-demo: configure web
	cmake --build --preset $(PRESET) --target strata

# The demo simulates the reference survey and a dig on the same site, ingests both into a
# store (poses: each log localized by its own navigation records), lists the versions,
# verifies the store, reports the dig's volume, exports the site DEM (COG) and serves the
# store with the web app at the printed URL (Ctrl-C stops). A second run reuses what
# exists. DEMO_BIND=0.0.0.0:8080 serves beyond this machine.
DEMO_BIND ?= 127.0.0.1:8080
WEB := clients/web/dist
DEMO := demo-data
demo: build-demo
	@test -f $(DEMO)/bejanca/survey.slog || \
	  $(STRATA) simulate --scenario bejanca --out $(DEMO)/bejanca
	@test -f $(DEMO)/dig/survey_2.slog || \
	  $(STRATA) simulate --scenario excavation --base $(DEMO)/bejanca --out $(DEMO)/dig
	$(STRATA) ingest $(DEMO)/bejanca/survey.slog --store $(DEMO)/store --version-every 300
	$(STRATA) ingest $(DEMO)/dig/survey_1.slog --store $(DEMO)/store
	$(STRATA) ingest $(DEMO)/dig/survey_2.slog --store $(DEMO)/store
	$(STRATA) versions --store $(DEMO)/store
	$(STRATA) verify --store $(DEMO)/store
	@test -f $(DEMO)/dig-volume.txt || { \
	  last=$$($(STRATA) versions --store $(DEMO)/store --json | python3 -c 'import json,sys; print(json.load(sys.stdin)[-1]["id"])'); \
	  echo "== the dig: volume between the two surveys of it (versions $$((last - 1)) and $$last)"; \
	  $(STRATA) diff --store $(DEMO)/store --from $$((last - 1)) --to $$last; } > $(DEMO)/dig-volume.txt
	@cat $(DEMO)/dig-volume.txt
	@test -f $(DEMO)/site.tif || $(STRATA) export dem --store $(DEMO)/store --out $(DEMO)/site.tif
	@echo "== serving: open http://$(DEMO_BIND)/ (API: http://$(DEMO_BIND)/api/v1/site)"
	$(STRATA) serve --store $(DEMO)/store --bind $(DEMO_BIND) $(if $(wildcard $(WEB)/index.html),--web $(WEB))

unit: build
	ctest --preset $(PRESET) -j2

fuzz: setup
	tests/fuzz/run.sh $(FUZZ_SECONDS)

# ASan + UBSan (preset asan): the log reader's and the server core's suites (what
# `make test` runs), or every suite (about an hour of building on 2 cores).
sanitize: setup
	tests/sanitize/run.sh
sanitize-all: setup
	tests/sanitize/run.sh all

# The dependency rules of ARCHITECTURE.md: a forbidden #include fails here, before the build.
layers:
	scripts/check_layers

# Fuzzers, the web client's unit tests, the sanitizer suites, the browser tests and a bounded
# soak (mixed reads while ingesting; fails on any error or on memory growth past the caches)
# first, so that ctest's summary closes the output.
SOAK_MINUTES ?= 2
test: layers build
	tests/fuzz/run.sh $(FUZZ_SECONDS)
	cd clients/web && npm test
	tests/sanitize/run.sh
	tests/e2e/run.sh $(BUILD)
	SOAK_CHECK=1 bench/soak.sh $(SOAK_MINUTES) $(BUILD)
	ctest --preset $(PRESET) -j2

bench: build
	$(BUILD)/bench/log_bench

clean:
	rm -rf build
