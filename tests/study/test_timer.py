"""the GL_TIME_ELAPSED timer the benchmarks use on a hardware GPU
(csrc/timer.c): begin and end must pair, and the method is chosen by the
renderer (glFinish on llvmpipe, whose queries miss the rasteriser)."""
import math

import pytest

from surfpart import errors
from surfpart_study.bench import common as C


def test_timer_pairs_and_returns_milliseconds(ctx):
    with pytest.raises(errors.StateError, match="no timer running"):
        ctx.timer_end()
    ctx.timer_begin()
    with pytest.raises(errors.StateError, match="a timer is running"):
        ctx.timer_begin()
    t = ctx.texture(64, 64)
    ms = ctx.timer_end()
    assert isinstance(ms, float) and math.isfinite(ms)
    t.release()


def test_timer_method_follows_the_renderer(ctx, monkeypatch):
    monkeypatch.delenv("SURFPART_TIMER", raising=False)
    assert C.timer_method(ctx) == (C.FINISH if "llvmpipe" in ctx.renderer else C.QUERY)
    monkeypatch.setenv("SURFPART_TIMER", "query")
    assert C.timer_method(ctx) == C.QUERY
    timing = C.time_gpu(ctx, lambda: ctx.texture(8, 8).release(), "query", repeats=2, warmup=0)
    assert timing.method == C.QUERY and len(timing.samples_ms) == 2
    monkeypatch.setenv("SURFPART_TIMER", "finish")
    assert C.time_interleaved(ctx, {"a": ctx.finish}, repeats=2, warmup=0)["a"].method == C.FINISH
