"""What the figure reproductions share: the record of one figure (its
images beside the thesis' caption) and the shipped scenes they start from."""
from dataclasses import dataclass, field

from surfpart import paths
from surfpart.pipeline import Pipeline
from surfpart.scene import load_scene


@dataclass
class Figure:
    number: str
    caption: str
    images: list = field(default_factory=list)   # (file name, label)
    config: str = ""
    notes: str = ""


def scene(name, **ov):
    return load_scene(paths.SCENES / name, overrides=ov or None)


def pipe(ctx, scene):
    return Pipeline(ctx, scene, timing=False)


def run_for(pipe, seconds):
    """Frames until `seconds` of surface time have passed since now."""
    steps = int(round(seconds / pipe.dt))
    per = pipe.scene.steps_per_frame
    for _ in range(max(1, steps // per)):
        pipe.frame(render=False)
