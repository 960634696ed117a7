"""`surfpart run SCENE`: runs a scene, writes PNG frames, a
stats.json with the run report (passes, draw calls, bytes moved, time per
stage, per frame and in total; the sizes used; with scene.quality_every the
coverage, evenness and residual, surfpart.quality) and, with --dump, the
particles of every frame (.npy, or .ply / .vtk with normals and density
for ParaView, Blender and MeshLab: --dump-format, surfpart.export) and the
atoms as .npy."""
import json
import os
import sys
from pathlib import Path

import numpy as np

from .export import write_particles
from .sequence import sequence_scene
from .gl import Context
from .image import write_png
from .io import SUFFIXES
from .pipeline import Pipeline
from .scene import load_scene


def run_scene(scene, out, backend=None, frames=None, dump=False, quiet=True, mp4=False, seed=None,
              dump_format="npy"):
    """Runs `scene` (a Scene), writes its outputs into `out`; returns the
    summary dict that stats.json holds. dump: each frame's particles as
    particles_NNNN.<dump_format> (surfpart.export: npy, ply or vtk) and the
    atoms as atoms_NNNN.npy."""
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
                    _dump(pipe, out, i, dump_format)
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


def profile_lines(summary):
    """The run's profile as text: the first frame's stages and the median
    played frame's (stats.json's total.first_frame and frames[].ms)."""
    t = summary["total"]
    p = t.get("first_frame") or {}
    if not p:
        return []
    st = p["settle"]
    lines = [f"first frame {p['total_ms']:.0f} ms: sizing {p['sizing_ms']:.0f}, setup {p['setup_ms']:.0f}, "
             f"hash build {p['hash_build_ms']:.0f}, upload {p['hash_upload_ms']:.0f}, seeding "
             f"{p['seeding_ms']:.0f} ({p['seed_method']}), settle {st['wall_ms']:.0f} ({st['steps']} steps: "
             f"constraint {st['constraint_ms']:.0f}, repulsion search {st['search_ms']:.0f}, integrate "
             f"{st['integrate_ms']:.0f})" + (f", frame 0 {p['frame0_ms']['frame_total']:.0f} (render "
                                            f"{p['frame0_ms']['render']:.0f})" if "frame0_ms" in p else "")
             + (f", quality measures {p['frame0_quality_ms']:.0f}" if p.get("frame0_quality_ms") else "")]
    played = summary["frames"][1:]
    if played:
        keys = list(played[0]["ms"])
        med = {k: float(np.median([f["ms"][k] for f in played])) for k in keys}
        q = [f["quality"]["ms"] for f in played if "quality" in f]
        lines.append(f"played frame (median of {len(played)}) {med['frame_total']:.0f} ms: "
                     + ", ".join(f"{k} {v:.0f}" for k, v in med.items() if k != "frame_total")
                     + (f"; quality measures {np.median(q):.0f} ms on {len(q)} frame(s)" if q else ""))
    return lines


def _dump(pipe, out, i, fmt):
    """--dump: frame i's particles (surfpart.export) and atoms (.npy)."""
    st = pipe.state()
    write_particles(out / f"particles_{i:04d}.{fmt}", st, fmt)
    np.save(out / f"atoms_{i:04d}.npy", st["atom_positions"])
    if "particle_ids" in st:    # a vertex order re-sorts the indices: the seeded index of each row
        np.save(out / f"particle_ids_{i:04d}.npy", st["particle_ids"])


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


def main(scene_path, out, overrides=None, backend=None, frames=None, dump=False, quiet=False, mp4=False,
         dump_format="npy"):
    """`surfpart run`: loads the scene with its overrides, runs it, prints
    where the outputs went."""
    scene = open_scene(scene_path, overrides)
    for w in scene.warnings:
        print(f"warning: {w}", file=sys.stderr)
    summary = run_scene(scene, out, backend=backend, frames=frames, dump=dump, quiet=quiet, mp4=mp4,
                        dump_format=dump_format)
    t = summary["total"]
    for w in t.get("warnings", []):
        print(f"warning: {w}", file=sys.stderr)
    for q in t.get("quality", []):
        print(f"frame {q['frame']}: {q['alive']} particles, coverage {q['coverage']['coverage']:.4f}, "
              f"nearest-neighbour cv {q['evenness']['cv']:.3f}, {100 * q['residual']['within']:.1f} % within "
              f"1 % of T", file=sys.stderr)
    for line in profile_lines(summary):
        print(line, file=sys.stderr)
    print(f"wrote {t['frames']} frame(s) to {out}/ ({', '.join(f'{k} x{v}' for k, v in t['pass_counts'].items())}); "
          f"stats in {out}/stats.json")
    return 0
