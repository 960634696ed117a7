// constraint.frag - one step of the surface particles (3.3.1, 3.4.1, 3.5):
// the velocity constraint of Eq 36 with the environment velocity of
// Eq 37-38, then Euler integration of the position (Figure 14, steps 0-2).
//
// Per particle p, over the atoms a_j (velocities v_j) that the spatial hash
// returns (3.6.2-3.6.3) and that lie within the radius h:
//   g_j    = c grad W(p - a_j, h)                  F^{x-a_j}, the atom's part of F^x
//   F      = c sum_j W(p - a_j, h)                 Eq 43
//   F^x    = sum_j g_j
//   F^q.q' = sum_j (-g_j) . v_j                    Eq 50-51: F^{a_j} = -F^{x-a_j}
//   P_env  = sum_j |g_j| v_j / sum_j |g_j|         Eq 37-38, with VELOCITIES
//                                                  (Eq 37 prints positions: DEVIATIONS E-2)
//   P      = P_env + P_repulsion                   Eq 41
//   p'     = P - (F^x.P + F^q.q' + phi (F - T)) / (F^x.F^x) F^x
//                                                  Eq 36 with phi (F - T) (DEVIATIONS E-1)
// Defined behaviour where Eq 36 breaks down (DEVIATIONS N-SURF-*):
//   no atom within h (F = 0): the particle is lost; it keeps its position
//   with zero velocity (status 1);
//   F^x.F^x < eps (atom centre, midway between equal atoms): no correction,
//   velocity P (status 2);
//   a correction longer than max_step per step is shortened to it (status 3).
// Trapped particles: where F has a local minimum above T (pockets inside a
// dense fluid) or a local maximum below it, the descent of Eq 33 stops
// short of F = T. The w channel counts consecutive steps with
// |F - T| / T > u_trap_residual; with re-seeding on, a particle lost or
// trapped for u_trap_steps steps is placed inside a random atom's sphere and
// finds the surface again (DEVIATIONS N-SURF-TRAP).
// 3.8: SP_APPROX 1 (AMA, ama.glsl) and 2 (multipole,
// multipole.glsl) approximate a particle's neighbour cells; 2 and 3 (the
// multipole's exact peer) use Eq 59's kernel 1/|x - a| (no radius, floored
// at u_min_distance) for the atoms they read. SP_COUNT_LOOKUPS 1 writes the
// texel counts of atom_lookup.glsl into the normal output. Undefined (the
// default), the pass is the one described above.
#include "kernels.glsl"
#include "hash.glsl"
#include "particle_state.glsl"
#include "atom_lookup.glsl"

uniform sampler2D u_position;   // xyz position, w status
uniform sampler2D u_repulsion;  // xyz P_repulsion

uniform float u_radius;         // h of Eq 43
uniform float u_scale;          // c of Eq 43
uniform float u_threshold;      // T of Eq 24
uniform float u_feedback;       // phi of Eq 33
uniform float u_dt;
uniform float u_max_step;       // bound on the correction per step, world units
uniform float u_eps_grad2;      // F^x.F^x below this is degenerate
uniform float u_use_env;        // 1: P_env of Eq 37; 0: P = P_repulsion only (Figure 12)
uniform float u_atom_motion;    // 1: Eq 36's F^q.q' (atoms move during the step); 0: they rest
                                // (a file sequence's atoms jump once a frame: N-SEQ-VELOCITY)
uniform float u_reseed;         // 1: lost particles are re-seeded inside a random atom's sphere
uniform float u_seed;
uniform float u_step;
uniform float u_pool_count;     // entries in the attribute pools
uniform float u_trap_steps;     // re-seed (with u_reseed) after this many steps off the surface
uniform float u_trap_residual;  // "off the surface": |F - T| / T above this

layout(location = 0) out vec4 o_position;  // xyz, w status (0 ok, 1 lost, 2 degenerate, 3 clipped)
layout(location = 1) out vec4 o_velocity;  // xyz constrained velocity, w F at the old position
layout(location = 2) out vec4 o_normal;    // xyz outward unit normal -F^x/|F^x|, w |F^x|

float g_F;
vec3 g_Fx;
float g_Fq_qdot;
vec3 g_wv;
float g_w;
float g_inside;

// One contributor to the sums: an atom (F = c W, g = c grad W) or an
// approximated neighbour cell (ama.glsl, multipole.glsl). F^q.q' gets -g.v
// (Eq 50-51) and Eq 37-38 the weight |g| with the velocity v.
void sp_add_term(float F, vec3 g, vec3 v)
{
    g_F += F;
    g_Fx += g;
    g_Fq_qdot -= dot(g, v);
    float w = length(g);   // Eq 38
    g_wv += w * v;
    g_w += w;
    g_inside += 1.0;
}

#if SP_APPROX >= 2
uniform float u_min_distance;   // 1/|x - a| is taken at max(|x - a|, this)

// Eq 56 with Eq 59's kernel for one atom (modes 2, 3).
void sp_visit_atom(vec3 p, vec3 a, vec3 v)
{
    vec3 d = p - a;
    float r = length(d);
    float rr = max(r, u_min_distance);
    vec3 g = r < u_min_distance ? vec3(0.0) : (-u_scale / (rr * rr * rr)) * d;
    sp_add_term(u_scale / rr, g, v);
}
#else
// Called by sp_for_each_atom (atom_lookup.glsl) for each atom the hash returns.
void sp_visit_atom(vec3 p, vec3 a, vec3 v)
{
    vec3 d = p - a;
    if (dot(d, d) >= u_radius * u_radius) return;
    sp_add_term(u_scale * sp_surface_w(d, u_radius), u_scale * sp_surface_grad(d, u_radius), v);
}
#endif

#include "cell_records.glsl"
#include "ama.glsl"
#include "multipole.glsl"

float sp_rand(float a, float b, float c)
{
    return fract(sin(dot(vec4(a, b, c, u_seed), vec4(12.9898, 78.233, 37.719, 4.581))) * 43758.5453);
}

#ifndef SP_PROBE
#define SP_PROBE 0
#endif
#if SP_PROBE
// Probes (4.2's disconnected components and new holes, beyond the
// thesis: DEVIATIONS N-PROBE-1). u_occupancy counts the particles per bucket
// of a float hash of cells of side u_occ_cell (occupancy.vert, drawn before
// this step). A particle drawn at random with probability u_probe_rate, if
// another shares its cell, starts a probe: a random point in a random pool
// atom's sphere, moved onto F = T by SP_PROBE_NEWTON Newton steps of Eq 43
// (each bounded by h / 2); if it lands within 1 % of T and the 3 x 3 x 3
// cells around it hold fewer than u_probe_accept particles (1: none), the
// particle moves there: a part of the surface that none had reached.
uniform sampler2D u_occupancy;
uniform vec2 u_occ_size;
uniform float u_occ_hash;
uniform float u_occ_cell;
uniform float u_probe_rate;
uniform float u_probe_accept;   // land where the 27 cells hold fewer particles than this
// The adaptive count (N-ADAPT-1): u_adapt > 0 makes the particle
// count a budget and is the probability per step of a death or a fission.
// A dead particle has status 1 (lost: no pass sees it) and the stuck count
// SP_DEAD (never reached by counting, which stops at 4096); it is born where
// its probe lands, or beside its partner texel's particle when that one's
// Eq 45 density (the repulsion texture's w) is below u_fission_sigma; a live
// one dies where its density exceeds u_death_sigma. u_alive_init >= 0: for
// this one step, the particles from that index on die (the budget's unused
// part).
uniform float u_adapt;
uniform float u_death_sigma;
uniform float u_fission_sigma;
uniform float u_alive_init;
const float SP_DEAD = 4097.0;

float sp_occupancy(vec3 cell)
{
    float bucket = sp_hash_cell(cell, u_occ_hash);
    return texture(u_occupancy, sp_texel_uv(bucket, u_occ_size.x, 1.0 / u_occ_size)).x;
}

float sp_occupancy_around(vec3 x)
{
    vec3 c = sp_cell(x, u_occ_cell, 0.0);
    float n = 0.0;
    for (float i = -1.0; i <= 1.0; i += 1.0)
        for (float j = -1.0; j <= 1.0; j += 1.0)
            for (float k = -1.0; k <= 1.0; k += 1.0)
                n += sp_occupancy(c + vec3(i, j, k));
    return n;
}

// F and F^x at q through the hash (the globals of sp_add_term).
void sp_probe_field(vec3 q)
{
    g_F = 0.0; g_Fx = vec3(0.0); g_Fq_qdot = 0.0; g_wv = vec3(0.0); g_w = 0.0; g_inside = 0.0;
    sp_for_each_atom(q);
}

bool sp_probe(float index, out vec3 q)
{
    float e = min(floor(sp_rand(index, u_step, 5.0) * u_pool_count), u_pool_count - 1.0);
    vec3 a = texture(u_atom_pos, sp_texel_uv(e, u_pool_size.x, 1.0 / u_pool_size)).xyz;
    vec3 r = vec3(sp_rand(index, u_step, 6.0), sp_rand(index, u_step, 7.0),
                  sp_rand(index, u_step, 8.0)) * 2.0 - 1.0;
    q = a + 0.9 * u_radius * (length(r) > 1.0 ? normalize(r) : r);
    for (float k = 0.0; k < float(SP_PROBE_NEWTON); k += 1.0) {
        sp_probe_field(q);
        float g2 = dot(g_Fx, g_Fx);
        if (g_inside == 0.0 || g2 < u_eps_grad2) return false;
        vec3 step = (g_F - u_threshold) / g2 * g_Fx;
        float len = length(step);
        q -= len > 0.5 * u_radius ? step * (0.5 * u_radius / len) : step;
    }
    sp_probe_field(q);
    return g_inside > 0.0 && abs(g_F - u_threshold) <= 0.01 * u_threshold
        && sp_occupancy_around(q) < u_probe_accept;
}
#endif

void main()
{
    float index = sp_fragment_index(gl_FragCoord.xy);
    if (index >= u_count) {
        o_position = vec4(0.0);
        o_velocity = vec4(0.0);
        o_normal = vec4(0.0);
        return;
    }
    vec2 uv = sp_fragment_uv(gl_FragCoord.xy);
    vec4 p4 = texture(u_position, uv);
    vec3 p = p4.xyz;
    float stuck = sp_stuck(p4.w);
    vec4 rep4 = texture(u_repulsion, uv);
    vec3 p_rep = rep4.xyz;
#if SP_PROBE
    if (u_adapt > 0.0 && (stuck >= SP_DEAD || (u_alive_init >= 0.0 && index >= u_alive_init))) {
        vec3 q;
        o_position = vec4(p, 1.0 + 4.0 * SP_DEAD);
        o_velocity = vec4(0.0);
        o_normal = vec4(0.0);
        if (u_alive_init >= 0.0) return;
        // fission: the partner texel's particle, alive and seen in pass 1 with
        // a density below u_fission_sigma, puts this one half a spacing (a
        // quarter cell) beside it; the constraint takes it onto F = T. The
        // partner is index - k mod n with one k in [1, n) per step: every
        // particle is some dead texel's partner at most once a step
        float k = 1.0 + min(floor(sp_rand(0.0, u_step, 14.0) * (u_count - 1.0)), u_count - 2.0);
        float partner = mod(index - k + u_count, u_count);
        vec2 puv = sp_particle_uv(partner);
        vec4 pp = texture(u_position, puv);
        float ps = texture(u_repulsion, puv).w;
        if (sp_rand(index, u_step, 13.0) < u_adapt && sp_status(pp.w) != 1.0 && ps >= 0.0
            && ps < u_fission_sigma) {
            vec3 r = vec3(sp_rand(index, u_step, 10.0), sp_rand(index, u_step, 11.0),
                          sp_rand(index, u_step, 12.0)) * 2.0 - 1.0;
            vec3 dir = length(r) > 1e-3 ? normalize(r) : vec3(1.0, 0.0, 0.0);
            o_position = vec4(pp.xyz + 0.25 * u_occ_cell * dir, 0.0);
            return;
        }
        if (sp_rand(index, u_step, 4.0) < u_probe_rate && sp_probe(index, q)) {
            o_position = vec4(q, 0.0);             // born on the surface, at rest
            o_velocity = vec4(0.0, 0.0, 0.0, g_F);
            float gb = length(g_Fx);
            o_normal = gb > 0.0 ? vec4(-g_Fx / gb, gb) : vec4(0.0);
        }
        return;
    }
#endif

    g_F = 0.0; g_Fx = vec3(0.0); g_Fq_qdot = 0.0; g_wv = vec3(0.0); g_w = 0.0; g_inside = 0.0;
#if SP_COUNT_LOOKUPS
    g_lookups = vec4(0.0);
#endif
    sp_for_each_atom(p);

    bool trapped = g_inside > 0.0 && stuck >= u_trap_steps;
    if (g_inside == 0.0 || (trapped && u_reseed > 0.5)) {   // F = 0: out of reach of every atom
#if SP_PROBE
        if (u_adapt > 0.0 && u_reseed > 0.5) {
            // with the adaptive count a lost or trapped particle dies and the
            // births (fission, probes) re-seed it where the surface lacks
            // particles; a random atom's sphere lies mostly inside the fluid,
            // in the pockets it was trapped by (N-ADAPT-1)
            o_position = vec4(p, 1.0 + 4.0 * SP_DEAD);
            o_velocity = vec4(0.0);
            o_normal = vec4(0.0);
            return;
        }
#endif
        if (u_reseed > 0.5 && u_pool_count > 0.0) {
            // a random pool entry (an atom, weighted by its cells in method A)
            // and a random point in its sphere; deterministic per renderer
            float e = min(floor(sp_rand(index, u_step, 0.0) * u_pool_count), u_pool_count - 1.0);
            vec3 a = texture(u_atom_pos, sp_texel_uv(e, u_pool_size.x, 1.0 / u_pool_size)).xyz;
            vec3 r = vec3(sp_rand(index, u_step, 1.0), sp_rand(index, u_step, 2.0),
                          sp_rand(index, u_step, 3.0)) * 2.0 - 1.0;
            p = a + 0.9 * u_radius * (length(r) > 1.0 ? normalize(r) : r);
            stuck = 0.0;
        }
        o_position = vec4(p, 1.0 + 4.0 * min(stuck + 1.0, 4096.0));
        o_velocity = vec4(0.0);
        o_normal = vec4(0.0);
#if SP_COUNT_LOOKUPS
        o_normal = g_lookups;
#endif
        return;
    }
    vec3 p_env = g_w > 0.0 ? g_wv / g_w : vec3(0.0);
    vec3 P = u_use_env * p_env + p_rep;               // Eq 41
    float g2 = dot(g_Fx, g_Fx);
    vec3 vel = P;
    float status = 2.0;
    if (g2 >= u_eps_grad2) {
        float lam = (dot(g_Fx, P) + u_atom_motion * g_Fq_qdot + u_feedback * (g_F - u_threshold)) / g2;  // Eq 36
        vec3 corr = lam * g_Fx;
        float step_len = length(corr) * u_dt;
        status = 0.0;
        if (step_len > u_max_step) {
            corr *= u_max_step / step_len;
            status = 3.0;
        }
        vel = P - corr;
    }
    float grad_len = sqrt(g2);
    stuck = abs(g_F - u_threshold) > u_trap_residual * u_threshold ? min(stuck + 1.0, 4096.0) : 0.0;
    o_position = vec4(p + vel * u_dt, status + 4.0 * stuck);      // Euler (Figure 14 step 2)
    o_velocity = vec4(vel, g_F);
    o_normal = g2 >= u_eps_grad2 ? vec4(-g_Fx / grad_len, grad_len) : vec4(0.0, 0.0, 0.0, grad_len);
#if SP_COUNT_LOOKUPS
    o_normal = g_lookups;
#endif
#if SP_PROBE
    vec3 q;
    if (sp_rand(index, u_step, 4.0) < u_probe_rate && sp_occupancy(sp_cell(p, u_occ_cell, 0.0)) >= 2.0
        && sp_probe(index, q)) {
        o_position = vec4(q, 0.0);                 // on the surface (F within 1 % of T), at rest
        o_velocity = vec4(0.0, 0.0, 0.0, g_F);
        float gl = length(g_Fx);
        o_normal = gl > 0.0 ? vec4(-g_Fx / gl, gl) : vec4(0.0);
    } else if (rep4.w > u_death_sigma && sp_rand(index, u_step, 9.0) < u_adapt) {
        o_position = vec4(p, 1.0 + 4.0 * SP_DEAD);   // dies where crowded (Witkin and Heckbert)
        o_velocity = vec4(0.0);
        o_normal = vec4(0.0);
    }
#endif
}
