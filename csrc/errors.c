/* errors.c - the error funnel: result names, texts and the per-thread last
 * error message (the GLFW/stb pattern: return a code, keep the message). */
#include "internal.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

static _Thread_local char sp__message[2048];

sp_result sp__fail(sp_result code, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(sp__message, sizeof sp__message, fmt, ap);
    va_end(ap);
    return code;
}

const char *sp_last_error(void) { return sp__message; }

void sp_clear_error(void) { sp__message[0] = '\0'; }

const char *sp_result_name(int result)
{
    switch (result) {
#define SP__NAME(name, value, text) case value: return #name;
        SP_RESULT_LIST(SP__NAME)
#undef SP__NAME
    default: return "SP_ERR_UNKNOWN";
    }
}

const char *sp_result_text(int result)
{
    switch (result) {
#define SP__TEXT(name, value, text) case value: return text;
        SP_RESULT_LIST(SP__TEXT)
#undef SP__TEXT
    default: return "unknown result code";
    }
}

uint32_t sp_version(void)
{
    return ((uint32_t)SP_VERSION_MAJOR << 16) | ((uint32_t)SP_VERSION_MINOR << 8) |
           (uint32_t)SP_VERSION_PATCH;
}

#define SP__STR2(x) #x
#define SP__STR(x) SP__STR2(x)
const char *sp_version_string(void)
{
    return SP__STR(SP_VERSION_MAJOR) "." SP__STR(SP_VERSION_MINOR) "." SP__STR(SP_VERSION_PATCH);
}

double sp__now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec * 1e-6;
}

int sp__all_finite(const float *v, size_t n)
{
    for (size_t i = 0; i < n; ++i)
        if (!isfinite(v[i])) return 0;
    return 1;
}
