"""The Shader Model 3.0 profile of the faithful path, checked
(docs/SM3_PROFILE.md). The thesis' target was a GeForce 6800 (1.4, 3.7.2):
ps_3_0 / vs_3_0 and what that hardware did beside them. Two kinds of rule:

source rules, on the text the C loader compiles (sp_shader_source:
includes expanded once, the program's defines applied, comments removed and
#if evaluated by pcpp, a C99 preprocessor, so only the code that compiles
is judged):

  integer-ops        no integer or bit operators (<< >> & | ^ % ~ and their
                     assignments) and no bit-cast or pack functions: the
                     hardware had float arithmetic only (3.6.2)
  integer-types      no int, uint, ivec, uvec, integer samplers, integer
                     literals with u; an int loop counter with literal
                     bounds, used only as an array index or in float(), is
                     ps_3_0's `loop aL, i#` and allowed
  vertex-id          no gl_VertexID / gl_InstanceID / gl_PrimitiveID
  integer-texture-access  no texelFetch, textureSize, textureOffset,
                     textureGather: SM 3.0 read textures at float
                     coordinates (tex2D, tex2Dlod)
  interpolation      no flat / noperspective varyings
  render-targets     a fragment shader writes at most 4 outputs (ps_3_0 oC0-3)
  varyings           a vertex shader passes at most 10 vec4 varyings
                     (ps_3_0 input registers v0-v9)
  vertex-samplers    a vertex shader samples at most 4 textures (vs_3_0)
  samplers           a fragment shader samples at most 16 (ps_3_0 s0-s15)
  loop-nesting       loops nest at most 4 deep, through calls too (ps_3_0)

draw-state rules, on what the C library recorded of every draw of a
program (sp_context_get_programs):

  render-targets     at most 4 targets per draw (multiple render targets)
  blend-fp16         additive blending only into 16-bit float targets: the
                     GeForce 6 blended FP16 render targets, not FP32
  vertex-texture-format  a points draw (vertex texture fetch) samples
                     RGBA32F textures only: the GeForce 6's vertex texture
                     fetch read 32-bit float formats

and one data rule the shaders cannot state: a data-dependent loop (a bucket
walk) runs at most 255 iterations on ps_3_0 (`loop aL, i#`, count <= 255),
so the hash's largest bucket must stay within it (`loop-iterations`,
checked on the hash's stats by `check_hash`).

DEFAULT_PATH lists the passes of the default path, APPROXIMATIONS the
thesis' 3.8 options that stay inside the profile, OPTIONS the measured
options that leave it, each with the rules it breaks.
"""
import io
import re
from pathlib import Path
from dataclasses import dataclass

import pcpp

# ---------------------------------------------------------------- what is checked

# pass -> (vertex shader, fragment shader): the default path (Figure 16)
DEFAULT_PATH = {
    "constraint (Eq 36-38)": ("fullscreen.vert", "constraint.frag"),
    "pass 1: positions (3.6.4)": ("positions.vert", "positions.frag"),
    "pass 2: repulsion (Eq 45-46)": ("repulsion.vert", "repulsion.frag"),
    "repulsion integration (Eq 47)": ("fullscreen.vert", "repulsion_integrate.frag"),
    "dispersion (Eq 48)": ("fullscreen.vert", "dispersion.frag"),
    "render (point sprites)": ("sprite.vert", "sprite.frag"),
}

# 3.8's approximations: options, inside the profile. approx mode -> name
APPROXIMATIONS = {"ama": "AMA (3.8.4)", "ama_lens": "AMA, lens kernel (N-AMA-3)",
                  "multipole": "multipole (3.8.1-3.8.3)", "inverse_exact": "1/r exact peer"}

# the gather variant of pass 2 (`[effects.repulsion] search =
# "gather"`), an option beside the scatter pass, inside the profile
GATHER_PASS = ("fullscreen.vert", "repulsion_gather.frag")

# option -> where it is switched, the file that marks it "outside the Shader
# Model 3.0 profile", and the rules it breaks: the measured options outside
# the profile. Their scene keys are surfpart.scene.variants.OUTSIDE_SM3_PROFILE.
OPTIONS = {
    "uint32 hash": {"switch": "[hash] function = \"uint32\" (DEVIATIONS N-HASH-UINT)",
                    "scene": ("hash.function", "uint32"), "code": "glsl/hash.glsl",
                    "rules": {"integer-ops", "integer-types"}},
    "fp32 accumulation": {"switch": "[effects.repulsion] accumulate = \"fp32\" (DEVIATIONS N-SM3-BLEND)",
                          "scene": ("effects.repulsion.accumulate", "fp32"), "code": "csrc/neighbours.c",
                          "rules": {"blend-fp16"}},
    "rgba16f state": {"switch": "[surface] format = \"rgba16f\"", "scene": ("surface.format", "rgba16f"),
                      "code": "csrc/surfpart.h", "rules": {"vertex-texture-format"}},
    # compute shaders (GL 4.3): not a vs_3_0/ps_3_0 stage at all; the checker
    # reads their text (every SP_STAGE) for the source rules they break
    "compute pass 1": {"switch": "[effects.repulsion] pass1 = \"compute\" (DEVIATIONS N-COMPUTE-PASS1)",
                       "scene": ("effects.repulsion.pass1", "compute"), "code": "glsl/pass1.comp",
                       "compute": "pass1.comp",
                       "rules": {"integer-ops", "integer-types", "integer-texture-access"}},
    "compute render": {"switch": "[camera] rasteriser = \"compute\" (DEVIATIONS N-COMPUTE-RENDER)",
                       "scene": ("camera.rasteriser", "compute"), "code": "glsl/raster_tiled.comp",
                       "compute": "raster_tiled.comp",
                       "rules": {"integer-ops", "integer-types", "integer-texture-access"}},
    "pass 2 by compute (benchmark)": {"switch": "bench compute_pass2 (glsl/pass2_scatter.comp; a prototype)",
                                      "scene": None, "code": "glsl/pass2_scatter.comp",
                                      "compute": "pass2_scatter.comp",
                                      "rules": {"integer-ops", "integer-types", "integer-texture-access"}},
    "lookup benchmark": {"switch": "bench lookups (glsl/bench_lookup.frag; SP_FETCH 1: texelFetch)",
                         "scene": None, "code": "glsl/bench_lookup.frag",
                         "rules": {"integer-ops", "integer-types", "integer-texture-access"}},
}
MARK = "outside the Shader Model 3.0 profile"

SOURCE_RULES = ("integer-ops", "integer-types", "vertex-id", "integer-texture-access",
                "interpolation", "render-targets", "varyings", "vertex-samplers", "samplers",
                "loop-nesting")
DRAW_RULES = ("render-targets", "blend-fp16", "vertex-texture-format")
MAX_TARGETS, MAX_VARYINGS, MAX_VERTEX_SAMPLERS, MAX_SAMPLERS, MAX_LOOP_NESTING = 4, 10, 4, 16, 4
MAX_LOOP_ITERATIONS = 255

_INT_OPS = {"<<", ">>", "&", "|", "^", "%", "~", "<<=", ">>=", "&=", "|=", "^=", "%="}
_INT_FUNCS = {"floatBitsToInt", "floatBitsToUint", "intBitsToFloat", "uintBitsToFloat",
              "bitfieldExtract", "bitfieldInsert", "bitfieldReverse", "bitCount", "findLSB",
              "findMSB", "packHalf2x16", "unpackHalf2x16", "packUnorm2x16", "unpackUnorm2x16",
              "packSnorm2x16", "unpackSnorm2x16", "packUnorm4x8", "unpackUnorm4x8",
              "packSnorm4x8", "unpackSnorm4x8", "uaddCarry", "usubBorrow", "umulExtended",
              "imulExtended"}
_INT_TYPES = re.compile(r"^(u?int|[iu]vec[234]|[iu]sampler\w+)$")
_VERTEX_ID = {"gl_VertexID", "gl_InstanceID", "gl_PrimitiveID"}
_TEX_INT = {"texelFetch", "texelFetchOffset", "textureSize", "textureOffset", "textureGather",
            "textureGatherOffset", "textureGatherOffsets", "textureQueryLod", "textureQueryLevels"}
_INTERP = {"flat", "noperspective"}
_LOOPS = {"for", "while", "do"}
_TOKEN = re.compile(r"\s*(?:(?P<id>[A-Za-z_]\w*)|(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?[uUfF]?"
                    r"|0[xX][0-9a-fA-F]+[uU]?)|(?P<op><<=|>>=|<<|>>|&&|\|\||\^\^|[-+*/%&|^!=<>]=|"
                    r"\+\+|--|[-+*/%&|^~!=<>?:;,.(){}\[\]]))")


@dataclass(frozen=True)
class Violation:
    rule: str
    where: str       # "file:line" or the program for a draw-state rule
    text: str        # what broke it

    def __str__(self):
        return f"{self.where}: [{self.rule}] {self.text}"


# ---------------------------------------------------------------- the source side

def preprocess(source):
    """The code that compiles: the loader's text (sp_shader_source) through
    a C preprocessor, #version dropped. The loader's "#line L N // name"
    lines give each input line its file and line; pcpp sees one file (its
    own #line output then counts input lines). Returns [(file, line, text)]
    of the non-empty lines."""
    lines, where = [], []
    file, line = "<defines>", 1
    for ln in source.splitlines():
        m = re.match(r"\s*#line\s+(\d+)\s+\d+\s*//\s*(\S+)", ln)
        if m:
            file, line = m.group(2), int(m.group(1))
            lines.append("")
            where.append((file, 0))
            continue
        lines.append("" if re.match(r"\s*#\s*(version|extension)\b", ln) else ln)
        where.append((file, line))
        line += 1
    pp = pcpp.Preprocessor()
    pp.line_directive = "#line"
    pp.compress = 0
    pp.parse("\n".join(lines) + "\n", "<source>")
    buf = io.StringIO()
    pp.write(buf)
    if pp.return_code:
        raise ValueError(f"preprocessing failed ({pp.return_code} errors)")
    out, n = [], 1
    for ln in buf.getvalue().splitlines():
        m = re.match(r'#line\s+(\d+)', ln)
        if m:
            n = int(m.group(1))
            continue
        if ln.strip() and 0 < n <= len(where):
            out.append((*where[n - 1], ln))
        n += 1
    return out


def tokens(lines):
    """[(token, "file:line")] of preprocessed lines."""
    out = []
    for file, line, text in lines:
        pos = 0
        while pos < len(text):
            m = _TOKEN.match(text, pos)
            if not m or m.end() == pos:
                if text[pos:].strip():
                    out.append((text[pos:].strip()[0], f"{file}:{line}"))
                break
            out.append((m.group(m.lastgroup), f"{file}:{line}"))
            pos = m.end()
    return out


def _counter_loops(toks):
    """Indices of `int` tokens that open a ps_3_0-style counter loop
    `for (int k = <lit>; k <cmp> <lit>; ++k)` whose counter is used only as
    an array index or in float(k)."""
    ok = set()
    for i in range(len(toks) - 14):
        t = [x for x, _ in toks[i:i + 15]]
        if t[0] != "for" or t[1] != "(" or t[2] != "int":
            continue
        k = t[3]
        if not (t[4] == "=" and re.fullmatch(r"\d+", t[5]) and t[6] == ";" and t[7] == k
                and t[8] in ("<", "<=", ">", ">=", "!=") and re.fullmatch(r"\d+", t[9]) and t[10] == ";"):
            continue
        if not (t[11:13] in (["++", k], ["--", k]) or t[11:13] in ([k, "++"], [k, "--"])) or t[13] != ")":
            continue
        body = _block(toks, i + 14)
        uses = [j for j in range(i + 14, body) if toks[j][0] == k]
        if all((toks[j - 1][0] == "[" and toks[j + 1][0] == "]")
               or (toks[j - 2][0] == "float" and toks[j - 1][0] == "(" and toks[j + 1][0] == ")")
               for j in uses):
            ok.add(i + 2)
    return ok


def _block(toks, start):
    """The index after the statement or {block} that begins at start."""
    if start < len(toks) and toks[start][0] == "{":
        depth = 0
        for j in range(start, len(toks)):
            depth += {"{": 1, "}": -1}.get(toks[j][0], 0)
            if depth == 0:
                return j + 1
        return len(toks)
    depth = 0
    for j in range(start, len(toks)):
        depth += {"(": 1, ")": -1, "{": 1, "}": -1}.get(toks[j][0], 0)
        if toks[j][0] == ";" and depth == 0:
            return j + 1
    return len(toks)


def _functions(toks):
    """{name: (body start, body end)} of the function definitions."""
    out, depth, i = {}, 0, 0
    while i < len(toks):
        t = toks[i][0]
        if t == "{":
            depth += 1
        elif t == "}":
            depth -= 1
        elif depth == 0 and t == "(" and i > 0 and re.fullmatch(r"[A-Za-z_]\w*", toks[i - 1][0]):
            j, d = i, 0
            while j < len(toks):
                d += {"(": 1, ")": -1}.get(toks[j][0], 0)
                if d == 0:
                    break
                j += 1
            if j + 1 < len(toks) and toks[j + 1][0] == "{":
                end = _block(toks, j + 1)
                out[toks[i - 1][0]] = (j + 1, end)
                i = end
                continue
        i += 1
    return out


def _loop_depths(toks, funcs):
    """The deepest loop nesting reached from main(), calls followed."""
    memo = {}

    def depth_of(name, stack=()):
        if name in memo:
            return memo[name]
        if name in stack or name not in funcs:
            return 0
        start, end = funcs[name]
        best, open_loops = 0, []       # end indices of the loops around the current token
        for j in range(start, end):
            open_loops = [e for e in open_loops if e > j]
            t = toks[j][0]
            if t in _LOOPS:
                k = j + 1
                if t != "do":          # skip the (header)
                    d = 0
                    while k < end:
                        d += {"(": 1, ")": -1}.get(toks[k][0], 0)
                        k += 1
                        if d == 0:
                            break
                open_loops.append(_block(toks, k))
                best = max(best, len(open_loops))
            elif t in funcs and j + 1 < end and toks[j + 1][0] == "(":
                best = max(best, len(open_loops) + depth_of(t, stack + (name,)))
        memo[name] = best
        return best

    return depth_of("main")


def compute_source(ctx, name, stage, defines=""):
    """The text csrc/compute.c compiles for stage `stage` of a compute
    shader (its header, then the file; compute shaders take no #include)."""
    head = (f"#version 430 core\n#define SP_STAGE {stage}\n#define SP_LOCAL_X 64\n#define SP_LOCAL_Y 1\n"
            f"{defines}\n#line 1\n")
    return head + (Path(ctx.info()["glsl_dir"]) / name).read_text()


def check_source(source, stage):
    """The source-rule violations of one stage's text ("vert" or "frag")."""
    toks = tokens(preprocess(source))
    counters = _counter_loops(toks)
    found = []
    outs, samplers, depth = [], [], 0
    for i, (t, where) in enumerate(toks):
        depth += {"{": 1, "}": -1}.get(t, 0)
        if t in _INT_OPS:
            found.append(Violation("integer-ops", where, f"operator {t}"))
        elif t in _INT_FUNCS:
            found.append(Violation("integer-ops", where, f"{t}()"))
        elif _INT_TYPES.match(t) and i not in counters:
            found.append(Violation("integer-types", where, t))
        elif re.fullmatch(r"(\d+|0[xX][0-9a-fA-F]+)[uU]", t):
            found.append(Violation("integer-types", where, f"literal {t}"))
        elif t in _VERTEX_ID:
            found.append(Violation("vertex-id", where, t))
        elif t in _TEX_INT:
            found.append(Violation("integer-texture-access", where, f"{t}()"))
        elif t in _INTERP:
            found.append(Violation("interpolation", where, t))
        if depth == 0 and t == "out" and (i == 0 or toks[i - 1][0] in (";", "}", ")", "flat", "smooth")):
            outs.append(where)
        if depth == 0 and t.startswith("sampler") and i > 0 and toks[i - 1][0] == "uniform":
            samplers.append(where)
    if stage == "frag" and len(outs) > MAX_TARGETS:
        found.append(Violation("render-targets", outs[MAX_TARGETS],
                               f"{len(outs)} fragment outputs: at most {MAX_TARGETS}"))
    if stage == "vert" and len(outs) > MAX_VARYINGS:
        found.append(Violation("varyings", outs[MAX_VARYINGS],
                               f"{len(outs)} varyings: at most {MAX_VARYINGS}"))
    limit = MAX_VERTEX_SAMPLERS if stage == "vert" else MAX_SAMPLERS
    if len(samplers) > limit:
        found.append(Violation("vertex-samplers" if stage == "vert" else "samplers", samplers[limit],
                               f"{len(samplers)} samplers: at most {limit}"))
    d = _loop_depths(toks, _functions(toks))
    if d > MAX_LOOP_NESTING:
        main = next((w for j, (t, w) in enumerate(toks[:-1]) if t == "main" and toks[j + 1][0] == "("), "main")
        found.append(Violation("loop-nesting", main, f"loops nest {d} deep from main(), calls followed: "
                                                    f"at most {MAX_LOOP_NESTING}"))
    return found


# ---------------------------------------------------------------- programs and draws

def check_record(ctx, rec):
    """Both stages' source rules and the draw-state rules of one program
    record (surfpart.gl.Context.programs())."""
    name = f"{rec['vert']} + {rec['frag']}"
    found = []
    for file, stage in ((rec["vert"], "vert"), (rec["frag"], "frag")):
        found += check_source(ctx.shader_source(file, rec["defines"] or None), stage)
    if rec["max_targets"] > MAX_TARGETS:
        found.append(Violation("render-targets", name, f"a draw wrote {rec['max_targets']} targets"))
    if rec["blend_fp32"]:
        found.append(Violation("blend-fp16", name, f"{rec['blend_fp32']} draws blended into RGBA32F"))
    if rec["points_fp16_textures"]:
        found.append(Violation("vertex-texture-format", name,
                               f"{rec['points_fp16_textures']} points draws sampled a non-RGBA32F texture"))
    return found


def check_programs(ctx, records=None):
    """{program name: [Violation]} over every program the context built."""
    records = ctx.programs() if records is None else records
    return {f"{r['vert']} + {r['frag']}" + (f" [{_short(r['defines'])}]" if r["defines"] else ""):
            check_record(ctx, r) for r in records}


def check_hash(stats):
    """The data rule: the largest bucket within ps_3_0's 255 loop iterations."""
    m = int(stats["max_bucket_elements"])
    if m > MAX_LOOP_ITERATIONS:
        return [Violation("loop-iterations", "hash", f"largest bucket {m} entries: a ps_3_0 loop runs at "
                                                     f"most {MAX_LOOP_ITERATIONS} iterations")]
    return []


def pass_of(rec):
    """The default-path pass a record belongs to, or None."""
    for name, (v, f) in DEFAULT_PATH.items():
        if (rec["vert"], rec["frag"]) == (v, f):
            return name
    return None


def _short(defines):
    return ", ".join(re.findall(r"#define\s+(\w+\s+\S+)", defines))
