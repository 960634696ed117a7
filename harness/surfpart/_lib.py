"""ctypes bindings of csrc/surfpart.h, and nothing else.

The library is build/libsurfpart.so in the repository (surfpart.paths), or the file named
by $SURFPART_LIB (the sanitizer build uses that). Result codes are read from
the header's SP_RESULT_LIST, so the two cannot drift apart. Every function
that returns an sp_result goes through `call`, which raises the matching
exception from surfpart.errors with the library's message.
"""
import ctypes as C
import os
import re
from pathlib import Path

from . import errors
from .paths import HEADER, LIBRARY, ROOT


def _parse_results():
    text = HEADER.read_text()
    return {int(v): n for n, v in re.findall(r"X\((SP_\w+),\s*(\d+),", text)}


RESULT_NAMES = _parse_results()


# ------------------------------------------------------------------ structs

c_float_p = C.POINTER(C.c_float)
c_int32_p = C.POINTER(C.c_int32)


class ContextDesc(C.Structure):
    _fields_ = [("backend", C.c_int), ("debug", C.c_int), ("glsl_dir", C.c_char_p), ("gl_version", C.c_int)]


class ContextInfo(C.Structure):
    _fields_ = [
        ("backend", C.c_int),
        ("debug", C.c_int),
        ("max_texture_size", C.c_int),
        ("max_draw_buffers", C.c_int),
        ("max_point_size", C.c_float),
        ("platform", C.c_char * 64),
        ("gl_version", C.c_char * 128),
        ("gl_renderer", C.c_char * 128),
        ("gl_vendor", C.c_char * 128),
        ("glsl_version", C.c_char * 64),
        ("glsl_dir", C.c_char * 512),
        ("loop_budget", C.c_int),
        ("gl_version_number", C.c_int),
        ("compute", C.c_int),
        ("int64_atomics", C.c_int),
    ]


class ObjectCounts(C.Structure):
    _fields_ = [(n, C.c_int) for n in ("textures", "framebuffers", "programs", "buffers",
                                       "vertex_arrays")]


class DrawDesc(C.Structure):
    _fields_ = [
        ("primitive", C.c_int),
        ("count", C.c_int),
        ("blend", C.c_int),
        ("clear", C.c_int),
        ("clear_color", C.c_float * 4),
        ("depth_test", C.c_int),
    ]


class ProgramRecord(C.Structure):
    _fields_ = [
        ("vert", C.c_char * 64),
        ("frag", C.c_char * 64),
        ("defines", C.c_char * 1024),
        ("builds", C.c_int),
        ("draws", C.c_int),
        ("max_targets", C.c_int),
        ("blend_fp32", C.c_int),
        ("points_fp16_textures", C.c_int),
    ]


class AtomsDesc(C.Structure):
    _fields_ = [
        ("count", C.c_int),
        ("effects", C.c_uint),
        ("kernel_radius", C.c_float),
        ("rest_density", C.c_float),
        ("mass", C.c_float),
        ("stiffness", C.c_float),
        ("viscosity", C.c_float),
        ("dt", C.c_float),
        ("integrator", C.c_int),
        ("gravity", C.c_float * 3),
        ("box_min", C.c_float * 3),
        ("box_max", C.c_float * 3),
        ("wall_stiffness", C.c_float),
        ("bullet_position", C.c_float * 3),
        ("bullet_velocity", C.c_float * 3),
        ("bullet_radius", C.c_float),
        ("max_speed", C.c_float),
        ("threads", C.c_int),
    ]


class AtomsStats(C.Structure):
    _fields_ = [("density_evaluations", C.c_int64), ("pairs_tested", C.c_int64),
                ("pairs_within_h", C.c_int64)]


class HashDesc(C.Structure):
    _fields_ = [
        ("method", C.c_int),
        ("hash_size", C.c_int),
        ("cell_size", C.c_float),
        ("offset", C.c_float),
        ("radius", C.c_float),
        ("texture_width", C.c_int),
        ("max_texture_size", C.c_int),
        ("hash_function", C.c_int),
        ("threads", C.c_int),
    ]


class HashStats(C.Structure):
    _fields_ = [
        ("added_elements", C.c_int64),
        ("unique_grid_cells", C.c_int64),
        ("nonempty_buckets", C.c_int64),
        ("collision_pct", C.c_double),
        ("avg_elts_nonempty_grid", C.c_double),
        ("avg_elts_nonempty_hash", C.c_double),
        ("build_ms", C.c_double),
        ("bytes", C.c_int64),
        ("table_width", C.c_int),
        ("table_height", C.c_int),
        ("pool_width", C.c_int),
        ("pool_height", C.c_int),
        ("atom_count", C.c_int),
        ("max_bucket_elements", C.c_int64),
    ]


class SurfaceDesc(C.Structure):
    _fields_ = [
        ("particle_count", C.c_int),
        ("radius", C.c_float),
        ("scale", C.c_float),
        ("threshold", C.c_float),
        ("feedback", C.c_float),
        ("dt", C.c_float),
        ("max_step", C.c_float),
        ("eps_grad", C.c_float),
        ("kernel", C.c_int),
        ("no_environment", C.c_int),
        ("format", C.c_int),
        ("no_collision_filter", C.c_int),
        ("timing", C.c_int),
        ("hash_method", C.c_int),
        ("reseed_lost", C.c_int),
        ("seed", C.c_uint32),
        ("trap_steps", C.c_int),
        ("trap_residual", C.c_float),
        ("hash_function", C.c_int),
        ("atoms_at_rest", C.c_int),
        ("zero_is_value", C.c_uint),
    ]


class SurfaceStats(C.Structure):
    _fields_ = [(n, C.c_int64) for n in ("steps", "draw_calls", "passes", "bytes_uploaded",
                                         "bytes_read_back", "hash_uploads", "program_builds")] + [
        ("constraint_ms", C.c_double),
        ("render_ms", C.c_double),
        ("upload_ms", C.c_double),
        ("state_width", C.c_int),
        ("state_height", C.c_int),
        ("render_stage_ms", C.c_double * 2),
    ]


class Camera(C.Structure):
    _fields_ = [
        ("eye", C.c_float * 3),
        ("target", C.c_float * 3),
        ("up", C.c_float * 3),
        ("fov_y_degrees", C.c_float),
        ("near_plane", C.c_float),
        ("far_plane", C.c_float),
        ("sprite_radius", C.c_float),
        ("mode", C.c_int),
        ("background", C.c_float * 3),
        ("colour", C.c_float * 3),
        ("light_dir", C.c_float * 3),
        ("density_ref", C.c_float),
        ("zero_is_value", C.c_uint),
        ("rasteriser", C.c_int),
    ]


class NeighboursDesc(C.Structure):
    _fields_ = [
        ("resolution", C.c_int),
        ("radius", C.c_float),
        ("strength", C.c_float),
        ("damping", C.c_float),
        ("keep_normal", C.c_int),
        ("fixed_projection", C.c_int),
        ("dispersion_factor", C.c_float),
        ("max_speed", C.c_float),
        ("seed", C.c_uint32),
        ("accumulate_fp32", C.c_int),
        ("no_speed_limit", C.c_int),
        ("front_particle_reads", C.c_int),
        ("tangent_plane_dispersion", C.c_int),
        ("dispersion_exact", C.c_int),
        ("search", C.c_int),
        ("layers", C.c_int),
        ("zero_is_value", C.c_uint),
        ("pass1", C.c_int),
    ]


class NeighboursStats(C.Structure):
    _fields_ = [
        ("steps", C.c_int64),
        ("dispersion_events", C.c_int64),
        ("draw_calls", C.c_int64),
        ("search_ms", C.c_double),
        ("integrate_ms", C.c_double),
        ("dispersion_ms", C.c_double),
        ("point_size", C.c_int),
        ("pass1_ms", C.c_double),
        ("pass2_ms", C.c_double),
        ("window", C.c_int),
        ("pass1_stage_ms", C.c_double * 3),
    ]


# 3.8: per-cell records and the approximation of the constraint
class HashCellsDesc(C.Structure):
    _fields_ = [("enabled", C.c_int), ("merge_buckets", C.c_int), ("sphere_radius", C.c_float)]


class HashCellsStats(C.Structure):
    _fields_ = [
        ("records", C.c_int64),
        ("colliding_buckets", C.c_int64),
        ("max_records_per_bucket", C.c_int64),
        ("build_ms", C.c_double),
        ("bytes", C.c_int64),
        ("table_width", C.c_int),
        ("table_height", C.c_int),
        ("record_width", C.c_int),
        ("record_height", C.c_int),
        ("sphere_radius", C.c_float),
        ("merge_buckets", C.c_int),
    ]


class ApproxDesc(C.Structure):
    _fields_ = [
        ("mode", C.c_int),
        ("order", C.c_int),
        ("no_fallback", C.c_int),
        ("ama_kernel", C.c_int),
        ("fixed_atom_gradient", C.c_int),
        ("count_lookups", C.c_int),
        ("min_distance", C.c_float),
    ]


class ProbeDesc(C.Structure):
    """sp_probe_desc (csrc/adapt.c): field order as in surfpart.h."""
    _fields_ = [
        ("probes_per_step", C.c_int),
        ("cell_size", C.c_float),
        ("hash_size", C.c_int),
        ("newton_steps", C.c_int),
        ("accept_below", C.c_float),
        ("adapt_rate", C.c_float),
        ("death_sigma", C.c_float),
        ("fission_sigma", C.c_float),
        ("alive", C.c_int),
    ]


class VertexOrderDesc(C.Structure):
    """sp_vertex_order_desc (csrc/vertex_order.c): field order as in surfpart.h."""
    _fields_ = [
        ("order", C.c_int),
        ("reorder_every", C.c_int),
        ("batch", C.c_int),
        ("bounds_min", C.c_float * 3),
        ("bounds_max", C.c_float * 3),
        ("seed", C.c_uint32),
    ]


class VertexOrderStats(C.Structure):
    _fields_ = [
        ("reorders", C.c_int64),
        ("reorder_ms", C.c_double),
        ("moved", C.c_int64),
    ]


class Pass2BenchDesc(C.Structure):
    """sp_pass2_bench_desc (csrc/pass2_bench.c, a benchmark prototype)."""
    _fields_ = [
        ("fixed_point", C.c_int),
        ("count_contributions", C.c_int),
        ("max_contributors", C.c_int),
    ]


class Pass2BenchInfo(C.Structure):
    _fields_ = [
        ("float_atomics_available", C.c_int),
        ("float_atomics", C.c_int),
        ("scale", C.c_double),
        ("max_term", C.c_double),
        ("max_contributors", C.c_int),
        ("most_contributions", C.c_int),
        ("ms", C.c_double),
        ("stage_ms", C.c_double * 3),
    ]


class ParamInfo(C.Structure):
    _fields_ = [
        ("desc", C.c_char_p),
        ("name", C.c_char_p),
        ("type", C.c_int),
        ("min", C.c_double),
        ("max", C.c_double),
        ("min_open", C.c_int),
        ("max_open", C.c_int),
        ("default_value", C.c_double * 3),
        ("derived", C.c_int),
        ("zero_bit", C.c_uint),
        ("doc", C.c_char_p),
    ]


# the iso-surface ray cast (coverage reference picture)
class RaycastDesc(C.Structure):
    _fields_ = [("centre", C.c_float * 3), ("radius", C.c_float), ("step", C.c_float)]


class RaycastInfo(C.Structure):
    _fields_ = [("step", C.c_float), ("max_steps", C.c_int), ("ms", C.c_double)]


def struct_dict(s):
    """A ctypes Structure as a plain dict (arrays as lists, bytes as str)."""
    out = {}
    for name, _ in s._fields_:
        v = getattr(s, name)
        if isinstance(v, bytes):
            v = v.decode(errors="replace")
        elif hasattr(v, "_length_"):
            v = list(v)
        out[name] = v
    return out


# ------------------------------------------------------------------ loading

_R = C.c_int  # sp_result
_P = C.c_void_p  # opaque handle

# name: (restype, argtypes)
_SIGNATURES = {
    "sp_last_error": (C.c_char_p, []),
    "sp_result_name": (C.c_char_p, [C.c_int]),
    "sp_result_text": (C.c_char_p, [C.c_int]),
    "sp_clear_error": (None, []),
    "sp_version": (C.c_uint32, []),
    "sp_version_string": (C.c_char_p, []),
    # parameters
    "sp_param_count": (C.c_int, []),
    "sp_param_at": (C.POINTER(ParamInfo), [C.c_int]),
    "sp_param_find": (C.POINTER(ParamInfo), [C.c_char_p, C.c_char_p]),
    # context
    "sp_context_create": (_R, [C.POINTER(ContextDesc), C.POINTER(_P)]),
    "sp_context_destroy": (None, [_P]),
    "sp_context_get_info": (_R, [_P, C.POINTER(ContextInfo)]),
    "sp_context_get_object_counts": (_R, [_P, C.POINTER(ObjectCounts)]),
    "sp_context_finish": (_R, [_P]),
    "sp_context_check": (_R, [_P, C.c_char_p]),
    # textures
    "sp_texture_create": (_R, [_P, C.c_int, C.c_int, C.c_int, C.POINTER(_P)]),
    "sp_texture_destroy": (None, [_P]),
    "sp_texture_size": (_R, [_P, C.POINTER(C.c_int), C.POINTER(C.c_int)]),
    "sp_texture_upload": (_R, [_P, c_float_p, C.c_size_t]),
    "sp_texture_read": (_R, [_P, c_float_p, C.c_size_t]),
    "sp_texture_clear": (_R, [_P, c_float_p]),
    # programs
    "sp_program_create": (_R, [_P, C.c_char_p, C.c_char_p, C.c_char_p, C.POINTER(_P)]),
    "sp_program_destroy": (None, [_P]),
    "sp_program_set_float": (_R, [_P, C.c_char_p, C.c_int, c_float_p]),
    "sp_program_set_int": (_R, [_P, C.c_char_p, C.c_int]),
    "sp_program_set_mat4": (_R, [_P, C.c_char_p, c_float_p]),
    "sp_program_set_texture": (_R, [_P, C.c_char_p, C.c_int, _P]),
    "sp_draw": (_R, [_P, _P, C.POINTER(_P), C.c_int, C.POINTER(DrawDesc)]),
    "sp_shader_source": (_R, [_P, C.c_char_p, C.c_char_p, C.c_char_p, C.c_size_t,
                              C.POINTER(C.c_size_t)]),
    "sp_context_get_programs": (_R, [_P, C.POINTER(ProgramRecord), C.c_int, C.POINTER(C.c_int)]),
    # atoms
    "sp_atoms_desc_defaults": (None, [C.POINTER(AtomsDesc)]),
    "sp_atoms_create": (_R, [C.POINTER(AtomsDesc), c_float_p, c_float_p, C.POINTER(_P)]),
    "sp_atoms_destroy": (None, [_P]),
    "sp_atoms_step": (_R, [_P, C.c_int]),
    "sp_atoms_get": (_R, [_P, c_float_p, c_float_p, c_float_p]),
    "sp_atoms_set": (_R, [_P, c_float_p, c_float_p]),
    "sp_atoms_sph_forces": (_R, [_P, c_float_p]),
    "sp_atoms_max_dt": (C.c_float, [C.POINTER(AtomsDesc)]),
    "sp_atoms_get_stats": (_R, [_P, C.POINTER(AtomsStats)]),
    # hash
    "sp_hash_desc_defaults": (None, [C.POINTER(HashDesc)]),
    "sp_hash_create": (_R, [C.POINTER(HashDesc), C.POINTER(_P)]),
    "sp_hash_destroy": (None, [_P]),
    "sp_hash_build": (_R, [_P, c_float_p, c_float_p, C.c_int]),
    "sp_hash_get_stats": (_R, [_P, C.POINTER(HashStats)]),
    "sp_hash_get_textures": (_R, [_P, c_float_p, c_float_p, c_float_p]),
    "sp_hash_query": (_R, [_P, c_float_p, c_int32_p, C.c_int, C.POINTER(C.c_int)]),
    "sp_hash_indices": (_R, [c_float_p, C.c_int, C.c_float, C.c_float, C.c_int, c_float_p]),
    "sp_hash_buckets": (_R, [C.POINTER(HashDesc), c_float_p, C.c_int, c_float_p]),
    # the sizing grid's field (surfpart.sizing.field_grid)
    "sp_field_grid": (_R, [C.POINTER(C.c_double), C.POINTER(C.c_int64), C.c_int, C.POINTER(C.c_double), C.c_double, C.POINTER(C.c_double), C.POINTER(C.c_double), C.POINTER(C.c_int64),
                           C.c_int, C.POINTER(C.c_int64), C.c_int, C.c_int, C.c_double, C.c_double, C.c_double,
                           C.POINTER(C.c_double), C.c_int64]),
    # the mesh seeds' Poisson-disk subset (surfpart.seeding.poisson_subset)
    "sp_poisson_greedy": (_R, [C.POINTER(C.c_double), C.c_int, C.POINTER(C.c_int64), C.c_double,
                               C.POINTER(C.c_uint8)]),
    # surface
    "sp_surface_desc_defaults": (None, [C.POINTER(SurfaceDesc)]),
    "sp_surface_create": (_R, [_P, C.POINTER(SurfaceDesc), C.POINTER(_P)]),
    "sp_surface_destroy": (None, [_P]),
    "sp_surface_get_desc": (_R, [_P, C.POINTER(SurfaceDesc)]),
    "sp_surface_set_hash": (_R, [_P, _P]),
    "sp_surface_seed": (_R, [_P, c_float_p, C.c_int, C.c_uint32]),
    "sp_surface_step": (_R, [_P, C.c_int]),
    "sp_surface_read": (_R, [_P, c_float_p, c_float_p, c_float_p, c_float_p]),
    "sp_surface_write": (_R, [_P, c_float_p, c_float_p]),
    "sp_surface_render": (_R, [_P, C.POINTER(Camera), _P]),
    # meshes (a peer's surface through the same camera)
    "sp_mesh_create": (_R, [_P, c_float_p, C.c_int, C.POINTER(C.c_uint32), C.c_int, C.POINTER(_P)]),
    "sp_mesh_destroy": (None, [_P]),
    "sp_mesh_render": (_R, [_P, C.POINTER(Camera), _P]),
    "sp_camera_defaults": (None, [C.POINTER(Camera)]),
    "sp_surface_get_stats": (_R, [_P, C.POINTER(SurfaceStats)]),
    "sp_surface_reset_stats": (_R, [_P]),
    "sp_surface_texture": (_P, [_P, C.c_int]),
    # approximations of 3.8
    "sp_hash_set_cells": (_R, [_P, C.POINTER(HashCellsDesc)]),
    "sp_hash_get_cells_stats": (_R, [_P, C.POINTER(HashCellsStats)]),
    "sp_hash_get_cell_textures": (_R, [_P, c_float_p, c_float_p]),
    "sp_surface_set_approx": (_R, [_P, C.POINTER(ApproxDesc)]),
    "sp_surface_get_approx": (_R, [_P, C.POINTER(ApproxDesc)]),
    # probes for components no particle has found
    "sp_probe_desc_defaults": (None, [C.POINTER(ProbeDesc), C.c_int]),
    "sp_surface_set_probe": (_R, [_P, C.POINTER(ProbeDesc)]),
    "sp_surface_get_probe": (_R, [_P, C.POINTER(ProbeDesc)]),
    # the particles' storage order
    "sp_vertex_order_desc_defaults": (None, [C.POINTER(VertexOrderDesc)]),
    "sp_surface_set_vertex_order": (_R, [_P, C.POINTER(VertexOrderDesc)]),
    "sp_surface_get_vertex_order": (_R, [_P, C.POINTER(VertexOrderDesc), C.POINTER(VertexOrderStats)]),
    "sp_surface_reorder": (_R, [_P, c_int32_p]),
    "sp_morton_permutation": (_R, [C.POINTER(VertexOrderDesc), C.POINTER(C.c_float), C.c_int, c_int32_p]),
    "sp_surface_particle_ids": (_R, [_P, c_int32_p]),
    # neighbours and dispersion
    "sp_neighbours_desc_defaults": (None, [C.POINTER(NeighboursDesc)]),
    "sp_neighbours_create": (_R, [_P, C.POINTER(NeighboursDesc), C.POINTER(_P)]),
    "sp_neighbours_destroy": (None, [_P]),
    "sp_neighbours_get_desc": (_R, [_P, C.POINTER(NeighboursDesc)]),
    "sp_neighbours_set_bounds": (_R, [_P, c_float_p, C.c_float]),
    "sp_neighbours_step": (_R, [_P]),
    "sp_neighbours_disperse": (_R, [_P]),
    "sp_neighbours_read": (_R, [_P, c_float_p, c_float_p, c_float_p]),
    "sp_neighbours_get_stats": (_R, [_P, C.POINTER(NeighboursStats)]),
    "sp_neighbours_set_sizes": (_R, [_P, C.c_float, C.c_int, C.c_float]),
    # benchmark prototype: pass 2 by compute (csrc/pass2_bench.c)
    "sp_pass2_bench_create": (_R, [_P, C.POINTER(Pass2BenchDesc), C.POINTER(_P)]),
    "sp_pass2_bench_run": (_R, [_P, _P, C.POINTER(Pass2BenchInfo)]),
    "sp_pass2_bench_destroy": (None, [_P]),
    # iso-surface ray cast
    "sp_raycaster_create": (_R, [_P, C.POINTER(_P)]),
    "sp_raycaster_destroy": (None, [_P]),
    "sp_raycaster_render": (_R, [_P, C.POINTER(Camera), C.POINTER(RaycastDesc), _P, C.POINTER(RaycastInfo)]),
}

_lib = None


def lib():
    """The loaded library (loaded on first use, so `import surfpart` works
    before `make`)."""
    global _lib
    if _lib is None:
        path = Path(os.environ.get("SURFPART_LIB") or LIBRARY)
        if not path.is_absolute():
            path = ROOT / path
        if not path.exists():
            raise errors.SurfpartError(
                f"libsurfpart not found at {path}: run `make` first (or set SURFPART_LIB)")
        dll = C.CDLL(str(path))
        for name, (res, args) in _SIGNATURES.items():
            fn = getattr(dll, name, None)
            if fn is None:
                continue  # a module not built yet; calling it raises below
            fn.restype = res
            fn.argtypes = args
        _lib = dll
    return _lib


def fn(name):
    f = getattr(lib(), name, None)
    if f is None:
        raise errors.SurfpartError(f"{name} is not in the loaded libsurfpart")
    return f


class Releasable:
    """A context manager over `release()`, which the subclass defines."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


class Owned(Releasable):
    """A Python owner of one C handle (self._handle, None once released):
    `release()` destroys it and is safe to call twice; a context manager;
    released on garbage collection too. Subclasses name the C destroy
    function in DESTROY."""

    DESTROY = None
    _handle = None

    def release(self):
        """Destroys the C object; safe to call twice."""
        if self._handle is not None:
            fn(self.DESTROY)(self._handle)
            self._handle = None

    def __del__(self):
        try:
            self.release()
        except Exception:
            pass

    def _h(self):
        if self._handle is None:
            raise ValueError(f"{type(self).__name__}: already released")
        return self._handle


def raise_for(code):
    name = RESULT_NAMES.get(code, "SP_ERR_UNKNOWN")
    msg = (lib().sp_last_error() or b"").decode(errors="replace")
    cls = errors.BY_NAME.get(name, errors.SurfpartError)
    raise cls(f"{name}: {msg}" if msg else name, code=code, name=name)


def call(name, *args):
    """Calls an sp_result function; raises on failure."""
    rc = fn(name)(*args)
    if rc != 0:
        raise_for(rc)
    return rc


def fptr(a):
    """A float32 C-contiguous NumPy array as float*."""
    return a.ctypes.data_as(c_float_p)
