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

.PHONY: all asan setup run test test-asan test-quick test-softpipe clean golden-update bench repro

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

# One pytest process per backend: EGL and OSMesa each load their own Mesa
# dispatch, and a process keeps to one of them.
test: setup all
	@set -e; for b in $(BACKENDS); do \
	    echo "=== pytest, backend $$b"; \
	    SURFPART_BACKEND=$$b $(PY) -m pytest -q tests --durations=15 $(PYTEST_ARGS); \
	done

test-quick: setup all
	SURFPART_BACKEND=egl $(PY) -m pytest -q -x tests $(PYTEST_ARGS)

# The suite against the sanitizer build. Python itself is not instrumented,
# so the ASan runtime is preloaded; leaks inside Mesa and CPython are
# suppressed by tests/lsan.supp, leaks in libsurfpart are not.
# Sanitizer reports go to test-output/asan/ (pytest captures stderr) and
# are printed when the run fails.
test-asan: setup asan
	@rm -rf test-output/asan; mkdir -p test-output/asan; set -e; for b in $(BACKENDS); do \
	    echo "=== pytest under ASan+UBSan, backend $$b"; \
	    SURFPART_BACKEND=$$b SURFPART_LIB=build-asan/libsurfpart.so \
	    LD_PRELOAD="$$($(CC) -print-file-name=libasan.so) $$($(CC) -print-file-name=libubsan.so)" \
	    ASAN_OPTIONS=detect_leaks=1:abort_on_error=0:halt_on_error=1:allocator_may_return_null=1:log_path=$(CURDIR)/test-output/asan/asan \
	    LSAN_OPTIONS=suppressions=$(CURDIR)/tests/lsan.supp:print_suppressions=0 \
	    UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1:log_path=$(CURDIR)/test-output/asan/ubsan \
	    $(PY) -m pytest -q -p no:cacheprovider tests -m "not slow" $(PYTEST_ARGS) \
	    || { cat test-output/asan/* 2>/dev/null; exit 1; }; \
	    if grep -l -e "ERROR: " -e "runtime error" test-output/asan/* >/dev/null 2>&1; then \
	        cat test-output/asan/*; exit 1; fi; \
	done

# The render and pipeline goldens on a second renderer, Mesa's softpipe
# (docs/GOLDENS.md): one stored image or state holds on llvmpipe and
# softpipe. A few minutes; the failure report is test-output/golden/report.html.
test-softpipe: setup all
	GALLIUM_DRIVER=softpipe SURFPART_BACKEND=osmesa $(PY) -m pytest -q tests/study/test_render.py \
	    -k "render_golden or pipeline_golden or testpattern or lost_particles" $(PYTEST_ARGS)

golden-update: setup all
	$(SURFPART) golden update

clean:
	rm -rf build build-asan out
