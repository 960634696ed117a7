"""What the figure reproductions share: the record of one figure (its
images beside the thesis' caption, its measures and scorecard rows) and the
shipped scenes they start from."""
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
    measures: list = field(default_factory=list)  # lines of text: the numbers beside the pictures
    series: list = field(default_factory=list)    # (csv, png) file names of its time series
    rows: list = field(default_factory=list)      # scorecard rows (repro.verdicts.row)


def scene(name, **ov):
    return load_scene(paths.SCENES / name, overrides=ov or None)


def pipe(ctx, scene, timing=False):
    return Pipeline(ctx, scene, timing=timing)


def run_for(pipe, seconds):
    """Frames until `seconds` of surface time have passed since now."""
    steps = int(round(seconds / pipe.dt))
    per = pipe.scene.steps_per_frame
    for _ in range(max(1, steps // per)):
        pipe.frame(render=False)


# sizes from the surface (surfpart.sizing, DEVIATIONS N-SIZE-2): the
# sprite covers when the particles are even, h' = 2 sprite radii, strength
# STRENGTH_NUMBER h'^5 / dt^2
AUTO_SIZES = {"camera.sprite_radius": "auto", "effects.repulsion.radius": "auto",
              "effects.repulsion.resolution": "auto", "effects.repulsion.strength": "auto"}

VARIANTS = ("corrected", "thesis")
