"""The driver both fuzzers share (tests/study/test_fuzz_api.py, tests/lib/test_fuzz_scene.py).

In the normal suite a @fuzz test runs once, with a small derandomised
Hypothesis budget. With SURFPART_FUZZ_SECONDS set, the fuzz tests of a
module share that many seconds, each running again and again with fresh
random examples. The module's execution counts are printed at its end,
and written to $SURFPART_FUZZ_REPORT/<module>.json when that is set.
"""
import inspect
import json
import os
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

FUZZ_SECONDS = float(os.environ.get("SURFPART_FUZZ_SECONDS") or 0)


def hypothesis_settings(fuzz_examples, suite_examples, **fuzz_extra):
    """Hypothesis settings per run of a test: random and larger when fuzzing,
    derandomised and small in the normal suite."""
    if FUZZ_SECONDS:
        return settings(max_examples=fuzz_examples, deadline=None, derandomize=False, database=None,
                        suppress_health_check=list(HealthCheck), **fuzz_extra)
    return settings(max_examples=suite_examples, deadline=None, derandomize=True, database=None,
                    suppress_health_check=list(HealthCheck))


def fuzz_decorator(test_settings, counts, n_tests):
    """@fuzz for a module whose n_tests fuzz tests share FUZZ_SECONDS."""
    def fuzz(test):
        inner = test_settings(test)

        def run(*args, **kwargs):
            if not FUZZ_SECONDS:
                return inner(*args, **kwargs)
            end = time.monotonic() + FUZZ_SECONDS / n_tests
            while time.monotonic() < end:
                inner(*args, **kwargs)
                counts[f"{test.__name__}.rounds"] += 1

        run.__name__ = test.__name__
        run.__doc__ = test.__doc__
        # pytest must see the fixture parameters of `inner`, not of `run`
        run.__signature__ = inspect.signature(inner)
        return run
    return fuzz


def counts_reporter(module, counts):
    """A module-scoped autouse fixture that prints (and optionally writes)
    the module's execution counts when its tests are done."""
    @pytest.fixture(scope="module", autouse=True)
    def _report_counts():
        yield
        data = dict(sorted(counts.items()))
        print(f"\nfuzz execution counts ({module}):", json.dumps(data, indent=1))
        rep = os.environ.get("SURFPART_FUZZ_REPORT")
        if rep:
            Path(rep).mkdir(parents=True, exist_ok=True)
            (Path(rep) / f"{module}.json").write_text(
                json.dumps({"seconds": FUZZ_SECONDS, "counts": data}, indent=1))
    return _report_counts
