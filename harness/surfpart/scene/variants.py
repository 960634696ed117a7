"""The variant switch ([scene] variant) and the Shader Model 3.0 profile of
the scene's values: which keys the "thesis" variant sets, how they are set
over a scene file, and which values leave the faithful path's profile
(stats.json's sm3_profile_departures)."""
import json

from .messages import fmt

__all__ = ["VARIANTS", "OUTSIDE_SM3_PROFILE", "apply_variant", "sm3_departures"]

# [scene] variant: the corrected method (the default) or the thesis as
# printed, where it runs as printed (docs/DEVIATIONS.md, column "thesis
# variant"). The thesis variant sets its keys over the scene file's values
# (the shipped scenes spell the corrected ones out), an override (--set)
# still wins, and effect keys apply only to the effects the scene switches
# on. What the printed text cannot run stays corrected in both: Eq 36's
# feedback phi (F - T) (E-1) and Eq 37's velocities (E-2), the guards where
# Eq 36 divides by zero (N-REF-3, lost particles), the corner cells of
# method B read once (N-HASH-B). The printed constants (h = 3, the threshold
# 0.5 c W(0, h'), h' = the drawn particle's diameter) are the defaults
# already.
VARIANTS = {
    "corrected": {},
    "thesis": {
        "surface.collision_filter": False,              # N-HASH-FILTER: colliding cells read
        "surface.max_step": 1e6,                         # N-REF-4: the correction unbounded
        "effects.repulsion.damping": 0.0,                # N-REF-5: Eq 47 undamped
        "effects.repulsion.tangential": False,           # N-REF-6: the raw force integrated
        "effects.repulsion.speed_limit": False,          # N-NEIGH-3: |P_repulsion| unclamped
        "effects.repulsion.rotate_projection": False,    # N-NEIGH-2: one projection direction
        "effects.repulsion.own_pixel": False,            # N-NEIGH-1: the projected pixel's sums
        "effects.dispersion.tilt_inward": False,         # N-DISP-1: Figure 37's tangent plane
    },
}

# Scene values that leave the Shader Model 3.0 profile of the faithful path
# (docs/SM3_PROFILE.md; surfpart_study.sm3_profile.OPTIONS checks them).
OUTSIDE_SM3_PROFILE = {"hash.function": "uint32", "surface.format": "rgba16f",
                       "effects.repulsion.accumulate": "fp32", "effects.repulsion.pass1": "compute",
                       "camera.rasteriser": "compute"}


def apply_variant(raw, overrides):
    """Sets the chosen variant's values in `raw` (the file with the
    overrides applied), except where an override sets the key. Returns the
    variant and notes on the file values it replaced."""
    sc = raw.get("scene")
    variant = sc.get("variant", "corrected") if isinstance(sc, dict) else "corrected"
    notes = []
    if not isinstance(variant, str) or variant not in VARIANTS:
        return variant, notes               # reported by the validation
    for key, value in VARIANTS[variant].items():
        if key in overrides:
            continue
        parts = key.split(".")
        if parts[0] == "effects":
            fx = raw.get("effects")
            t = fx.get(parts[1]) if isinstance(fx, dict) else None
            if t is True:
                t = fx[parts[1]] = {"enabled": True}
            if not isinstance(t, dict) or t.get("enabled") is False:
                continue                    # the effect is not on in the scene
            d, leaf = t, parts[2]
        else:
            d, leaf = raw.setdefault(parts[0], {}), parts[1]
        if not isinstance(d, dict):
            continue                        # reported by the validation
        if leaf in d and d[leaf] != value:
            notes.append(f"scene.variant = \"{variant}\" sets {key} = {fmt(value)} "
                         f"(the file gives {fmt(d[leaf])})")
        d[leaf] = value
    return variant, notes


def sm3_departures(scene):
    """The scene's values outside the Shader Model 3.0 profile, as
    "key = value" (empty: the scene stays inside)."""
    out = []
    for key, value in OUTSIDE_SM3_PROFILE.items():
        sec, _, k = key.rpartition(".")
        table = scene.effects.get(sec.split(".")[1], {}) if sec.startswith("effects.") \
            else getattr(scene, sec)
        if table.get(k) == value:
            out.append(f"{key} = {json.dumps(value)}")
    return out

