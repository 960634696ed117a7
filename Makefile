# libsurfpart: see README.md. `make` builds the library, `make run` renders
# the default scene, `make test` runs the suite on both backends.
CC      ?= cc
CFLAGS_COMMON = -std=c11 -D_GNU_SOURCE -fPIC -fvisibility=hidden -ffp-contract=off -Wall -Wextra -Werror \
                -Wno-unused-parameter -Icsrc
CFLAGS  ?= -O2 -g
LDLIBS  = -Wl,--no-undefined -ldl -lm -lpthread
SRC     = $(wildcard csrc/*.c)
HDR     = $(wildcard csrc/*.h)
PY      = .venv/bin/python
SURFPART = .venv/bin/surfpart
BACKENDS ?= egl osmesa
# What make test runs (a path or node ids), pytest workers (pytest-xdist) per
# run (1: a single process).
TESTS   ?= tests
JOBS    ?= 2
XDIST   = $(if $(filter-out 0 1,$(JOBS)),-n $(JOBS) --dist worksteal)
# The sanitizer run: the library's tests and the study tests that drive its C
# modules (make test-asan-full: the whole suite). Later backends run the
# library's GL tests only: what differs between backends is context_*.c.
ASAN_TESTS = tests/lib tests/hard_cases $(addprefix tests/study/test_,$(addsuffix .py,\
             surface hash hash_gpu hash_uint32 atoms approx mesh timer fuzz_api gather peel probes quality \
             distribution))
ASAN_LATER_TESTS = tests/lib

.PHONY: all asan setup run test test-asan test-asan-full test-quick test-softpipe clean golden-update bench repro

all: build/libsurfpart.so

build/libsurfpart.so: $(SRC) $(HDR) Makefile
	@mkdir -p build
	$(CC) $(CFLAGS_COMMON) $(CFLAGS) -shared -o $@ $(SRC) $(LDLIBS)

# AddressSanitizer + UndefinedBehaviorSanitizer (+ LeakSanitizer, part of ASan).
build-asan/libsurfpart.so: $(SRC) $(HDR) Makefile
	@mkdir -p build-asan
	$(CC) $(CFLAGS_COMMON) -O1 -g -fno-omit-frame-pointer -fsanitize=address,undefined \
	    -fno-sanitize-recover=undefined -shared -o $@ $(SRC) $(LDLIBS)

asan: build-asan/libsurfpart.so

# Installs what is missing (Debian packages, .venv from requirements.txt);
# harmless to run twice.
setup: .venv/.installed
.venv/.installed: requirements.txt pyproject.toml harness/setup.sh
	bash harness/setup.sh
	@touch $@

run: setup all
	$(SURFPART) run scenes/default.toml --out out

# One pytest run per backend: EGL and OSMesa each load their own Mesa
# dispatch, and a process keeps to one of them. The first backend runs every
# test; later ones only those marked gl (tests/conftest.py: the tests that
# reach a GL context), the rest gives the same result on any backend.
test: setup all
	@set -e; mark=""; for b in $(BACKENDS); do \
	    echo "=== pytest, backend $$b$${mark:+ (-m $$mark)}"; \
	    SURFPART_BACKEND=$$b $(PY) -m pytest -q $(XDIST) $(TESTS) --durations=15 $${mark:+-m "$$mark"} $(PYTEST_ARGS); \
	    mark=gl; \
	done

test-quick: setup all
	SURFPART_BACKEND=egl $(PY) -m pytest -q -x tests $(PYTEST_ARGS)

# Tests against the sanitizer build. Python itself is not instrumented,
# so the ASan runtime is preloaded; leaks inside Mesa and CPython are
# suppressed by tests/lsan.supp, leaks in libsurfpart are not.
# Sanitizer reports go to test-output/asan/ (pytest captures stderr) and
# are printed when the run fails.
ASAN_ENV = SURFPART_LIB=build-asan/libsurfpart.so \
    LD_PRELOAD="$$($(CC) -print-file-name=libasan.so) $$($(CC) -print-file-name=libubsan.so)" \
    ASAN_OPTIONS=detect_leaks=1:abort_on_error=0:halt_on_error=1:allocator_may_return_null=1:log_path=$(CURDIR)/test-output/asan/asan \
    LSAN_OPTIONS=suppressions=$(CURDIR)/tests/lsan.supp:print_suppressions=0 \
    UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1:log_path=$(CURDIR)/test-output/asan/ubsan

# $(call asan_pytest,FIRST,LATER): the tests FIRST on the first backend, the
# gl-marked ones of LATER on the others; nothing marked slow.
define asan_pytest
@rm -rf test-output/asan; mkdir -p test-output/asan; set -e; tests="$(1)"; mark="not slow"; for b in $(BACKENDS); do \
    echo "=== pytest under ASan+UBSan, backend $$b (-m $$mark): $$tests"; \
    SURFPART_BACKEND=$$b $(ASAN_ENV) $(PY) -m pytest -q -p no:cacheprovider $(XDIST) $$tests -m "$$mark" $(PYTEST_ARGS) \
    || { cat test-output/asan/* 2>/dev/null; exit 1; }; \
    if grep -l -e "ERROR: " -e "runtime error" test-output/asan/* >/dev/null 2>&1; then \
        cat test-output/asan/*; exit 1; fi; \
    tests="$(2)"; mark="gl and not slow"; \
done
endef

# The library's tests and the C-heavy study ones (ASAN_TESTS).
test-asan: setup asan
	$(call asan_pytest,$(ASAN_TESTS),$(ASAN_LATER_TESTS))

# The whole suite (later backends: the gl-marked tests).
test-asan-full: setup asan
	$(call asan_pytest,tests,tests)

# The render and pipeline goldens on a second renderer, Mesa's softpipe
# (docs/GOLDENS.md): one stored image or state holds on llvmpipe and
# softpipe. A few minutes; the failure report is test-output/golden/report.html.
test-softpipe: setup all
	GALLIUM_DRIVER=softpipe SURFPART_BACKEND=osmesa $(PY) -m pytest -q $(XDIST) tests/study/test_render.py \
	    -k "render_golden or pipeline_golden or testpattern or lost_particles" $(PYTEST_ARGS)

golden-update: setup all
	$(SURFPART) golden update

clean:
	rm -rf build build-asan out
