/* timer.c - GL_TIME_ELAPSED queries: the right clock for a pass
 * on a hardware GPU, where glFinish + a CPU clock also counts the driver's
 * submission; on llvmpipe the query misses the deferred rasterisation, so
 * the benchmarks fence with glFinish there (surfpart_study.bench.common
 * names the method that made each number). One timer per context. */
#include "gl.h"

sp_result sp_context_timer_begin(sp_context *ctx)
{
    SP_TRY(sp__bind(ctx));
    if (ctx->timer_active)
        return sp__fail(SP_ERR_STATE, "sp_context_timer_begin: a timer is running (call sp_context_timer_end)");
    if (!ctx->timer_query) ctx->gl.GenQueries(1, &ctx->timer_query);
    ctx->gl.BeginQuery(GL_TIME_ELAPSED, ctx->timer_query);
    SP_TRY(sp__gl_check(ctx, "glBeginQuery(GL_TIME_ELAPSED)"));
    ctx->timer_active = 1;
    return SP_OK;
}

sp_result sp_context_timer_end(sp_context *ctx, double *ms)
{
    SP_CHECK_PTR(ms);
    SP_TRY(sp__bind(ctx));
    if (!ctx->timer_active)
        return sp__fail(SP_ERR_STATE, "sp_context_timer_end: no timer running (call sp_context_timer_begin)");
    ctx->gl.EndQuery(GL_TIME_ELAPSED);
    ctx->timer_active = 0;
    GLuint64 ns = 0;
    ctx->gl.GetQueryObjectui64v(ctx->timer_query, GL_QUERY_RESULT, &ns);   /* waits for the result */
    SP_TRY(sp__gl_check(ctx, "glGetQueryObjectui64v(GL_QUERY_RESULT)"));
    *ms = (double)ns * 1e-6;
    return SP_OK;
}
