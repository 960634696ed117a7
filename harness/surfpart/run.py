"""`surfpart run SCENE`: runs a scene, writes PNG frames, a
stats.json with the run report (passes, draw calls, bytes moved, time per
stage, per frame and in total; the sizes used; with scene.quality_every the
coverage, evenness and residual, surfpart.quality) and, with --dump, the
particle and atom arrays of every frame as .npy."""
import json
import os
import sys
from pathlib import Path

import numpy as np

from .sequence import sequence_scene
from .gl import Context
from .image import write_png
from .io import SUFFIXES
from .pipeline import Pipeline
from .scene import load_scene


def run_scene(scene, out, backend=None, frames=None, dump=False, quiet=True, mp4=False, seed=None):
    """Runs `scene` (a Scene), writes its outputs into `out`; returns the
    summary dict that stats.json holds."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n_frames = scene.frames if frames is None else int(frames)
    with Context(backend=backend) as ctx:
        with Pipeline(ctx, scene, seed=seed) as pipe:
            pipe.settle()
            bar = None
            if not quiet:
                from tqdm import tqdm
                bar = tqdm(total=n_frames, unit="frame", desc=scene.name, file=sys.stderr)
            paths = []
            for i in range(n_frames):
                image, rec = pipe.frame(render=True)
                path = out / f"frame_{i:04d}.png"
                write_png(path, image)
                paths.append(path)
                if dump:
                    st = pipe.state()
                    np.save(out / f"particles_{i:04d}.npy",
                            np.c_[st["position"], st["status"][:, None]].astype(np.float32))
                    np.save(out / f"atoms_{i:04d}.npy", st["atom_positions"])
                if bar is not None:
                    bar.update(1)
            if bar is not None:
                bar.close()
            summary = {"scene": scene.to_dict() if hasattr(scene, "to_dict") else str(scene.path),
                       "renderer": ctx.renderer, "backend": ctx.backend,
                       "timing_method": "glFinish + monotonic clock per pass",
                       "total": pipe.summary(), "frames": pipe.report}
    (out / "stats.json").write_text(json.dumps(summary, indent=2, default=_json_default))
    if mp4 and paths:
        _write_mp4(out / "frames.mp4", paths)
    return summary


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    return str(o)


def _write_mp4(path, frames):
    import cv2
    first = cv2.imread(str(frames[0]))
    h, w = first.shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25, (w, h))
    for f in frames:
        vw.write(cv2.imread(str(f)))
    vw.release()


def open_scene(path, overrides=None):
    """A scene file, or atom files to play (a folder, a {frame} pattern, one
    file) as sequence.sequence_scene."""
    p = str(path)
    if os.path.isdir(p) or os.path.splitext(p.replace("{", "").replace("}", ""))[1].lower() in SUFFIXES:
        return sequence_scene(p, overrides=overrides)
    return load_scene(p, overrides=overrides or None)


def main(scene_path, out, overrides=None, backend=None, frames=None, dump=False, quiet=False, mp4=False):
    """`surfpart run`: loads the scene with its overrides, runs it, prints
    where the outputs went."""
    scene = open_scene(scene_path, overrides)
    for w in scene.warnings:
        print(f"warning: {w}", file=sys.stderr)
    summary = run_scene(scene, out, backend=backend, frames=frames, dump=dump, quiet=quiet, mp4=mp4)
    t = summary["total"]
    for w in t.get("warnings", []):
        print(f"warning: {w}", file=sys.stderr)
    for q in t.get("quality", []):
        print(f"frame {q['frame']}: {q['alive']} particles, coverage {q['coverage']['coverage']:.4f}, "
              f"nearest-neighbour cv {q['evenness']['cv']:.3f}, {100 * q['residual']['within']:.1f} % within "
              f"1 % of T", file=sys.stderr)
    print(f"wrote {t['frames']} frame(s) to {out}/ ({', '.join(f'{k} x{v}' for k, v in t['pass_counts'].items())}); "
          f"stats in {out}/stats.json")
    return 0
