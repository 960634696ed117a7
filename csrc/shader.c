/* shader.c - shader programs loaded from glsl/ with #include resolved.
 *
 * Each stage's source is "#version 330 core", then the caller's defines,
 * then the file with every `#include "name.glsl"` line replaced by that file
 * (once per program, like #pragma once; nested includes allowed). `#line`
 * directives number each file as its own source string, and compile logs
 * are rewritten from "N:LINE(COL)" to "file.glsl:LINE(COL)", so an error
 * names the file and line it is in. */
#include "gl.h"

#include <ctype.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#define SP__MAX_FILES 32

typedef struct sp__src {
    char *buf;
    size_t len, cap;
    char files[SP__MAX_FILES][128];
    int nfiles;
} sp__src;

static int sp__append(sp__src *s, const char *text, size_t n)
{
    if (s->len + n + 1 > s->cap) {
        size_t cap = s->cap ? s->cap : 4096;
        while (cap < s->len + n + 1) cap *= 2;
        char *b = realloc(s->buf, cap);
        if (!b) return 0;
        s->buf = b;
        s->cap = cap;
    }
    memcpy(s->buf + s->len, text, n);
    s->len += n;
    s->buf[s->len] = '\0';
    return 1;
}

#define SP__MAX_SHADER_BYTES (1 << 20)

/* A regular file of at most 1 MiB, or NULL (a directory "opens" on Linux and
 * reports a size of LONG_MAX). */
static char *sp__read_file(const char *path, size_t *len)
{
    struct stat st;
    if (stat(path, &st) != 0 || !S_ISREG(st.st_mode) || st.st_size > SP__MAX_SHADER_BYTES) return NULL;
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    if (n < 0 || n > SP__MAX_SHADER_BYTES) {
        fclose(f);
        return NULL;
    }
    char *b = malloc((size_t)(n > 0 ? n : 0) + 1);
    if (b && n > 0 && fread(b, 1, (size_t)n, f) != (size_t)n) {
        free(b);
        b = NULL;
    }
    fclose(f);
    if (b) {
        b[n > 0 ? n : 0] = '\0';
        if (len) *len = (size_t)(n > 0 ? n : 0);
    }
    return b;
}

static sp_result sp__expand(sp_context *ctx, sp__src *s, const char *file, const char *from, int depth)
{
    if (depth > 8) return sp__fail(SP_ERR_SHADER, "%s: #include nested deeper than 8 (a cycle?)", from);
    for (int i = 0; i < s->nfiles; ++i)
        if (!strcmp(s->files[i], file)) return SP_OK; /* included once per program */
    if (s->nfiles >= SP__MAX_FILES) return sp__fail(SP_ERR_SHADER, "%s: more than %d included files", file, SP__MAX_FILES);
    int id = s->nfiles++;
    snprintf(s->files[id], sizeof s->files[id], "%s", file);

    char path[1024];
    snprintf(path, sizeof path, "%s/%s", ctx->glsl_dir, file);
    char *text = sp__read_file(path, NULL);
    if (!text)
        return sp__fail(SP_ERR_IO, "shader file '%s' not found (or not a regular file under 1 MiB) in glsl_dir '%s'%s%s",
                        file, ctx->glsl_dir,
                        from ? " (included from " : "", from ? from : "");
    /* the file's name after the source number (a comment: GLSL's #line takes
     * a number), so a checker of the expanded text can name the file too */
    char line[192];
    int n = snprintf(line, sizeof line, "#line 1 %d // %s\n", id, file);
    if (!sp__append(s, line, (size_t)n)) goto oom;
    int lineno = 1;
    for (char *p = text; *p;) {
        char *end = strchr(p, '\n');
        size_t len = end ? (size_t)(end - p) : strlen(p);
        char *q = p;
        while (q < p + len && isspace((unsigned char)*q)) ++q;
        if (!strncmp(q, "#include", 8)) {
            char *a = strchr(q, '"');
            char *b = a ? strchr(a + 1, '"') : NULL;
            if (!a || !b || b > p + len) {
                free(text);
                return sp__fail(SP_ERR_SHADER, "%s:%d: malformed #include (use #include \"file.glsl\")", file, lineno);
            }
            char inc[128];
            snprintf(inc, sizeof inc, "%.*s", (int)(b - a - 1), a + 1);
            char here[160];
            snprintf(here, sizeof here, "%s:%d", file, lineno);
            sp_result r = sp__expand(ctx, s, inc, here, depth + 1);
            if (r != SP_OK) {
                free(text);
                return r;
            }
            n = snprintf(line, sizeof line, "#line %d %d // %s\n", lineno + 1, id, file);
            if (!sp__append(s, line, (size_t)n)) goto oom;
        } else {
            if (!sp__append(s, p, len) || !sp__append(s, "\n", 1)) goto oom;
        }
        ++lineno;
        p = end ? end + 1 : p + len;
    }
    free(text);
    return SP_OK;
oom:
    free(text);
    return sp__fail(SP_ERR_OUT_OF_MEMORY, "shader source of %s: out of memory", file);
}

/* Rewrites "N:L(C)" (Mesa) and "N(L)" (NVIDIA) prefixes with file names. */
static void sp__map_log(const sp__src *s, const char *log, char *out, size_t size)
{
    size_t o = 0;
    for (const char *p = log; *p && o + 1 < size;) {
        int id, used = 0;
        if ((p == log || p[-1] == '\n') && sscanf(p, "%d:%n", &id, &used) == 1 && used > 0 &&
            id >= 0 && id < s->nfiles && isdigit((unsigned char)p[used])) {
            o += (size_t)snprintf(out + o, size - o, "%s:", s->files[id]);
            p += used;
            continue;
        }
        if ((p == log || p[-1] == '\n') && sscanf(p, "%d(%n", &id, &used) == 1 && used > 0 &&
            id >= 0 && id < s->nfiles) {
            o += (size_t)snprintf(out + o, size - o, "%s(", s->files[id]);
            p += used;
            continue;
        }
        out[o++] = *p++;
    }
    out[o < size ? o : size - 1] = '\0';
}

/* The one place a stage's text is put together: the version line
 * ("#version 330 core\n" unless `version` names another: the compute
 * options' 430), the defines, then the file with its includes expanded. On
 * failure s->buf is freed. */
static sp_result sp__source_v(sp_context *ctx, const char *version, const char *file, const char *defines,
                              sp__src *s)
{
    const char *head = version ? version : "#version 330 core\n";
    if (!sp__append(s, head, strlen(head)) ||
        (defines && !sp__append(s, defines, strlen(defines))) || !sp__append(s, "\n", 1)) {
        free(s->buf);
        s->buf = NULL;
        return sp__fail(SP_ERR_OUT_OF_MEMORY, "shader source: out of memory");
    }
    sp_result r = sp__expand(ctx, s, file, NULL, 0);
    if (r != SP_OK) {
        free(s->buf);
        s->buf = NULL;
    }
    return r;
}

static sp_result sp__source(sp_context *ctx, const char *file, const char *defines, sp__src *s)
{
    return sp__source_v(ctx, NULL, file, defines, s);
}

sp_result sp_shader_source(sp_context *ctx, const char *file, const char *defines, char *out, size_t size,
                           size_t *length)
{
    SP_CHECK_PTR(ctx);
    SP_CHECK_PTR(file);
    if (!out && size > 0) return sp__fail(SP_ERR_INVALID_ARGUMENT, "out is NULL but size = %zu", size);
    sp__src s = {0};
    SP_TRY(sp__source(ctx, file, defines, &s));
    if (length) *length = s.len;
    sp_result r = SP_OK;
    if (out && s.len + 1 <= size) memcpy(out, s.buf, s.len + 1);
    else if (out) r = sp__fail(SP_ERR_LIMIT, "size = %zu: the source of %s needs %zu bytes", size, file, s.len + 1);
    free(s.buf);
    return r;
}

sp_result sp__shader_compile(sp_context *ctx, GLenum stage, const char *version, const char *file,
                             const char *defines, GLuint *out)
{
    sp__src s = {0};
    SP_TRY(sp__source_v(ctx, version, file, defines, &s));
    sp_gl *gl = &ctx->gl;
    GLuint sh = gl->CreateShader(stage);
    const GLchar *src = s.buf;
    gl->ShaderSource(sh, 1, &src, NULL);
    gl->CompileShader(sh);
    GLint ok = 0;
    gl->GetShaderiv(sh, GL_COMPILE_STATUS, &ok);
    if (!ok) {
        char log[4096] = "", mapped[6144];
        gl->GetShaderInfoLog(sh, sizeof log, NULL, log);
        sp__map_log(&s, log, mapped, sizeof mapped);
        gl->DeleteShader(sh);
        free(s.buf);
        return sp__fail(SP_ERR_SHADER, "compiling %s shader %s failed:\n%s",
                        stage == GL_VERTEX_SHADER ? "vertex" : stage == GL_FRAGMENT_SHADER ? "fragment" : "compute",
                        file, mapped);
    }
    free(s.buf);
    *out = sh;
    return SP_OK;
}

sp_result sp__program_link(sp_context *ctx, GLuint p, const char *what)
{
    sp_gl *gl = &ctx->gl;
    gl->LinkProgram(p);
    GLint ok = 0;
    gl->GetProgramiv(p, GL_LINK_STATUS, &ok);
    if (ok) return SP_OK;
    char log[4096] = "";
    gl->GetProgramInfoLog(p, sizeof log, NULL, log);
    gl->DeleteProgram(p);
    return sp__fail(SP_ERR_SHADER, "linking %s failed:\n%s", what, log);
}

/* The context's record of (vert, frag, defines), added on first build. */
static int sp__record(sp_context *ctx, const char *vert, const char *frag, const char *defines)
{
    const char *d = defines ? defines : "";
    for (int i = 0; i < ctx->nrecords; ++i) {
        sp_program_record *r = &ctx->records[i];
        if (!strcmp(r->vert, vert) && !strcmp(r->frag, frag) && !strcmp(r->defines, d)) return i;
    }
    if (strlen(vert) >= sizeof ctx->records->vert || strlen(frag) >= sizeof ctx->records->frag ||
        strlen(d) >= sizeof ctx->records->defines)
        return -1; /* not recordable: the checker would see it missing */
    if (ctx->nrecords == ctx->caprecords) {
        int cap = ctx->caprecords ? 2 * ctx->caprecords : 16;
        sp_program_record *b = realloc(ctx->records, (size_t)cap * sizeof *b);
        if (!b) return -1;
        ctx->records = b;
        ctx->caprecords = cap;
    }
    sp_program_record *r = &ctx->records[ctx->nrecords];
    memset(r, 0, sizeof *r);
    snprintf(r->vert, sizeof r->vert, "%s", vert);
    snprintf(r->frag, sizeof r->frag, "%s", frag);
    snprintf(r->defines, sizeof r->defines, "%s", d);
    return ctx->nrecords++;
}

sp_result sp_context_get_programs(sp_context *ctx, sp_program_record *out, int capacity, int *count)
{
    SP_CHECK_PTR(ctx);
    SP_CHECK_PTR(count);
    if (capacity < 0 || (capacity > 0 && !out))
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "capacity = %d: must be >= 0, with out non-NULL when > 0",
                        capacity);
    *count = ctx->nrecords;
    int n = capacity < ctx->nrecords ? capacity : ctx->nrecords;
    if (n > 0) memcpy(out, ctx->records, (size_t)n * sizeof *out);
    return SP_OK;
}

sp_result sp_program_create(sp_context *ctx, const char *vert_file, const char *frag_file,
                            const char *defines, sp_program **out)
{
    SP_CHECK_PTR(out);
    *out = NULL;
    SP_CHECK_PTR(vert_file);
    SP_CHECK_PTR(frag_file);
    /* A fragment shader given as the vertex stage (or the reverse) makes
     * Mesa 22.3 read freed memory at link time: refuse it by name first. */
    size_t lv = strlen(vert_file), lf = strlen(frag_file);
    if (lv < 5 || strcmp(vert_file + lv - 5, ".vert") != 0)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "vert_file = '%s': a vertex shader file must end in .vert", vert_file);
    if (lf < 5 || strcmp(frag_file + lf - 5, ".frag") != 0)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "frag_file = '%s': a fragment shader file must end in .frag", frag_file);
    SP_TRY(sp__bind(ctx));
    sp_gl *gl = &ctx->gl;
    GLuint vs = 0, fs = 0;
    SP_TRY(sp__shader_compile(ctx, GL_VERTEX_SHADER, NULL, vert_file, defines, &vs));
    sp_result r = sp__shader_compile(ctx, GL_FRAGMENT_SHADER, NULL, frag_file, defines, &fs);
    if (r != SP_OK) {
        gl->DeleteShader(vs);
        return r;
    }
    GLuint p = gl->CreateProgram();
    gl->AttachShader(p, vs);
    gl->AttachShader(p, fs);
    gl->BindAttribLocation(p, SP_ATTRIB_CORNER, "a_corner");
    gl->BindAttribLocation(p, SP_ATTRIB_INDEX, "a_index");
    gl->DeleteShader(vs);     /* flagged: deleted with the program */
    gl->DeleteShader(fs);
    char what[300];
    snprintf(what, sizeof what, "%s + %s", vert_file, frag_file);
    SP_TRY(sp__program_link(ctx, p, what));
    sp_program *prog = calloc(1, sizeof *prog);
    if (!prog) {
        gl->DeleteProgram(p);
        return sp__fail(SP_ERR_OUT_OF_MEMORY, "sp_program_create: out of memory");
    }
    prog->ctx = ctx;
    prog->id = p;
    prog->record = sp__record(ctx, vert_file, frag_file, defines);
    if (prog->record >= 0) ctx->records[prog->record].builds++;
    snprintf(prog->name, sizeof prog->name, "%s+%s", vert_file, frag_file);
    ctx->counts.programs++;
    r = sp__gl_check(ctx, prog->name);
    if (r != SP_OK) {
        sp_program_destroy(prog);
        return r;
    }
    *out = prog;
    return SP_OK;
}

void sp_program_destroy(sp_program *prog)
{
    if (!prog) return;
    if (sp__bind(prog->ctx) == SP_OK) {
        prog->ctx->gl.DeleteProgram(prog->id);
        prog->ctx->counts.programs--;
    }
    free(prog);
}

static sp_result sp__uniform(sp_program *prog, const char *name, GLint *loc)
{
    SP_CHECK_PTR(prog);
    SP_CHECK_PTR(name);
    SP_TRY(sp__bind(prog->ctx));
    prog->ctx->gl.UseProgram(prog->id);
    *loc = prog->ctx->gl.GetUniformLocation(prog->id, name);
    return SP_OK;
}

sp_result sp_program_set_float(sp_program *prog, const char *name, int components, const float *v)
{
    GLint loc;
    SP_CHECK_PTR(v);
    if (components < 1 || components > 4)
        return sp__fail(SP_ERR_OUT_OF_RANGE, "uniform %s: components = %d must be in [1, 4]",
                        name ? name : "?", components);
    if (!sp__all_finite(v, (size_t)components))
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "uniform %s: value is not finite", name ? name : "?");
    SP_TRY(sp__uniform(prog, name, &loc));
    if (loc < 0) return SP_OK;
    sp_gl *gl = &prog->ctx->gl;
    switch (components) {
    case 1: gl->Uniform1fv(loc, 1, v); break;
    case 2: gl->Uniform2fv(loc, 1, v); break;
    case 3: gl->Uniform3fv(loc, 1, v); break;
    default: gl->Uniform4fv(loc, 1, v); break;
    }
    return sp__gl_check(prog->ctx, name);
}

sp_result sp_program_set_int(sp_program *prog, const char *name, int value)
{
    GLint loc;
    SP_TRY(sp__uniform(prog, name, &loc));
    if (loc >= 0) prog->ctx->gl.Uniform1i(loc, value);
    return sp__gl_check(prog->ctx, name);
}

sp_result sp_program_set_mat4(sp_program *prog, const char *name, const float *m)
{
    GLint loc;
    SP_CHECK_PTR(m);
    if (!sp__all_finite(m, 16))
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "uniform %s: matrix is not finite", name ? name : "?");
    SP_TRY(sp__uniform(prog, name, &loc));
    if (loc >= 0) prog->ctx->gl.UniformMatrix4fv(loc, 1, GL_FALSE, m);
    return sp__gl_check(prog->ctx, name);
}

sp_result sp_program_set_texture(sp_program *prog, const char *name, int unit, sp_texture *tex)
{
    GLint loc;
    if (unit < 0 || unit >= SP_MAX_TEXTURE_UNITS)
        return sp__fail(SP_ERR_OUT_OF_RANGE, "texture unit = %d: must be in [0, %d)", unit,
                        SP_MAX_TEXTURE_UNITS);
    SP_TRY(sp__uniform(prog, name, &loc));
    if (tex && tex->ctx != prog->ctx)
        return sp__fail(SP_ERR_INVALID_ARGUMENT, "texture for %s belongs to another context", name);
    prog->units[unit] = tex;
    if (loc >= 0) prog->ctx->gl.Uniform1i(loc, unit);
    return sp__gl_check(prog->ctx, name);
}
