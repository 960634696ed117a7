"""Leaks: creating and destroying a context and a full pipeline (SPH atoms,
hash, surface, neighbours with dispersion, a rendered frame) many times
leaves process memory and GL object counts flat.

    RSS      /proc/self/statm (resident pages), after a warm-up: Mesa and
             the Python allocator keep some memory from the first cycles
             (the compiled-shader cache, arenas), which is not a leak.
    objects  ctx.object_counts() (textures, framebuffers, programs, buffers,
             vertex arrays created through the library and not yet
             destroyed): exactly back to the context's own baseline after
             each pipeline is released. The baseline of a fresh context
             grows by one buffer at its first depth-tested draw (pass 1 of
             3.6.4): the context's shared depth renderbuffer (csrc/draw.c),
             kept for reuse and deleted with the context.

Normal suite: 50 cycles each. Marked slow: 1000 cycles of context + pipeline
(about 5 minutes on llvmpipe). The numbers are printed (pytest -s).
LeakSanitizer (make test-asan) checks the C side of the normal-suite cycles
too."""
import gc
import os

import pytest

from surfpart.gl import Context
from surfpart.pipeline import Pipeline
from surfpart.scene import parse_scene

from conftest import backend_name

PAGE = os.sysconf("SC_PAGE_SIZE")
# Under make test-asan the ASan runtime keeps freed memory in quarantine (RSS
# swings by tens of MiB): the RSS bounds are not checked there, the object
# counts are, and LeakSanitizer checks the C side at exit.
SANITIZED = "libasan" in os.environ.get("LD_PRELOAD", "")

SCENE = """
[scene]
seed = 3
frames = 1
steps_per_frame = 2
atom_steps_per_frame = 1
[atoms]
shape = "cube"
size = 9.6
spacing = 4.8
[surface]
particle_count = 512
[camera]
width = 32
height = 32
[effects.sph]
[effects.gravity]
[effects.constraint]
[effects.repulsion]
resolution = 64
[effects.dispersion]
interval = 0.05
"""


def rss_bytes():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * PAGE


def _scene():
    return parse_scene(SCENE, path="<leaks>")


def _pipeline_cycle(ctx, scene):
    """Build the pipeline, run a frame with every pass, release it."""
    with Pipeline(ctx, scene, timing=False) as pipe:
        pipe.settle(2)
        pipe.frame(render=True)
        assert pipe.neighbours is not None and pipe.atoms is not None
        assert pipe.neighbours.stats()["dispersion_events"] >= 1


def _with_depth_buffer(base):
    """A fresh context's counts once its shared depth renderbuffer exists."""
    return {**base, "buffers": base["buffers"] + 1}


def _context():
    from surfpart import errors
    try:
        return Context(backend=backend_name(), debug=True)
    except errors.BackendUnavailableError as exc:
        pytest.skip(f"backend {backend_name()} unavailable: {exc}")


def _measure_context_cycles(cycles, warmup):
    scene = _scene()
    for _ in range(warmup):
        with _context() as ctx:
            base = _with_depth_buffer(ctx.object_counts())
            _pipeline_cycle(ctx, scene)
            assert ctx.object_counts() == base
    gc.collect()
    rss0 = rss_bytes()
    samples = []
    for i in range(cycles):
        with _context() as ctx:
            base = _with_depth_buffer(ctx.object_counts())
            _pipeline_cycle(ctx, scene)
            after = ctx.object_counts()
            assert after == base, f"cycle {i}: objects {after} != {base}"
        if i % max(1, cycles // 10) == 0 or i == cycles - 1:
            gc.collect()
            samples.append((i, rss_bytes() - rss0))
    growth = rss_bytes() - rss0
    return rss0, growth, samples


def _report(name, cycles, rss0, growth, samples):
    print(f"\n{name}: {cycles} cycles, RSS at start {rss0 / 2**20:.1f} MiB, growth "
          f"{growth / 2**20:+.2f} MiB ({growth / cycles / 1024:+.2f} KiB per cycle); samples "
          + ", ".join(f"{i}: {g / 2**20:+.2f}" for i, g in samples))


def test_context_and_pipeline_cycles():
    """50 cycles of context + pipeline after 5 warm-up cycles: objects back
    to the baseline every cycle, RSS growth below 10 MiB."""
    rss0, growth, samples = _measure_context_cycles(50, warmup=5)
    _report("context + pipeline", 50, rss0, growth, samples)
    assert SANITIZED or growth < 10 * 2**20


def test_pipeline_cycles_in_one_context():
    """50 pipelines in one context: the object counts return exactly to the
    context's baseline after each, RSS growth below 10 MiB."""
    scene = _scene()
    with _context() as ctx:
        base = _with_depth_buffer(ctx.object_counts())
        for _ in range(3):
            _pipeline_cycle(ctx, scene)
            assert ctx.object_counts() == base
        gc.collect()
        rss0 = rss_bytes()
        samples = []
        for i in range(50):
            _pipeline_cycle(ctx, scene)
            assert ctx.object_counts() == base, f"cycle {i}: {ctx.object_counts()} != {base}"
            if i % 10 == 0 or i == 49:
                gc.collect()
                samples.append((i, rss_bytes() - rss0))
        growth = rss_bytes() - rss0
    _report("pipeline in one context", 50, rss0, growth, samples)
    assert SANITIZED or growth < 10 * 2**20


@pytest.mark.slow
def test_context_and_pipeline_1000_cycles():
    """1000 cycles of context + pipeline after 10 warm-up cycles: objects
    back to the baseline every cycle, RSS growth below 20 MiB in all."""
    rss0, growth, samples = _measure_context_cycles(1000, warmup=10)
    _report("context + pipeline", 1000, rss0, growth, samples)
    assert SANITIZED or growth < 20 * 2**20
