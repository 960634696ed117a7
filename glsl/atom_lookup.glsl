// atom_lookup.glsl - reading the spatial hash on the GPU (3.6.2, 3.6.3,
// Figure 18): a hash cell lookup in the cell table gives (offset, count) of
// a bucket; atom attribute lookups in the two pools give positions and
// velocities. Method A (SP_HASH_METHOD 0 or 1) reads the particle's own
// bucket; method B (2) reads the buckets of the 8 corners of the particle's
// box [p - r, p + r] (Table 4).
//
// SP_COLLISION_FILTER 1 (default): each pool entry carries in velocity.w the
// key Bx p1 + By p2 + Bz p3 of the grid cell it was inserted for, and only
// entries of the queried cell are used. Without it (0, the thesis as
// printed), atoms of other grid cells that collide into the bucket are read
// too, and an atom inserted for two colliding cells is counted twice
// (DEVIATIONS N-HASH-FILTER). The caller defines
//     void sp_visit_atom(vec3 p, vec3 atom_position, vec3 atom_velocity);
#include "addressing.glsl"

uniform sampler2D u_table;      // (offset, count, 0, 0) per bucket
uniform sampler2D u_atom_pos;   // (x, y, z, atom index)
uniform sampler2D u_atom_vel;   // (vx, vy, vz, cell key)
uniform vec2 u_table_size;
uniform vec2 u_pool_size;
uniform float u_cell;           // s of Eq 52
uniform float u_offset;         // c of Eq 52
uniform float u_hash_size;      // h of Eq 53
uniform float u_query_radius;   // r of the query box (method B)

#ifndef SP_HASH_METHOD
#define SP_HASH_METHOD 0
#endif
#ifndef SP_COLLISION_FILTER
#define SP_COLLISION_FILTER 1
#endif

void sp_visit_atom(vec3 p, vec3 a, vec3 v);

// 3.8: SP_COUNT_LOOKUPS 1 counts the texels read per particle in
// g_lookups = (table texels, atom pool texels, cell record texels, multipole
// cells read atom by atom); SP_APPROX 1 (AMA, ama.glsl) or 2 (multipole,
// multipole.glsl) replaces each neighbour cell of method B by its record,
// the particle's own cell B(p) staying exact. With neither defined this file
// compiles as before.
#ifndef SP_APPROX
#define SP_APPROX 0
#endif
#ifndef SP_COUNT_LOOKUPS
#define SP_COUNT_LOOKUPS 0
#endif
#if SP_COUNT_LOOKUPS
vec4 g_lookups;
#endif

// The atoms of the bucket whose table texel is `entry` = (first atom,
// atoms, ...): each pool entry's velocity texel, then, unless `only_key` is on
// and the entry belongs to another grid cell than `key`, its position texel.
// `only_key` is a constant at every call, so the test folds away.
// A bucket's entries are consecutive, so the walk steps the texel (col, row)
// by one: the same texel centres as sp_texel_uv(entry.x + k) (float
// integers below 2^24 are exact), without its division per entry.
void sp_visit_entry_atoms(vec3 p, float key, vec4 entry, bool only_key)
{
    vec2 inv = 1.0 / u_pool_size;
    vec2 tc = sp_texel_coord(entry.x, u_pool_size.x);
    for (float k = 0.0; k < entry.y; k += 1.0) {
        vec2 uv = (tc + vec2(0.5)) * inv;
        tc.x += 1.0;
        if (tc.x >= u_pool_size.x) { tc.x = 0.0; tc.y += 1.0; }
        vec4 av = texture(u_atom_vel, uv);
#if SP_COUNT_LOOKUPS
        g_lookups.y += 1.0;
#endif
        if (only_key && av.w != key) continue;
        vec4 ap = texture(u_atom_pos, uv);
#if SP_COUNT_LOOKUPS
        g_lookups.y += 1.0;
#endif
        sp_visit_atom(p, ap.xyz, av.xyz);
    }
}

// The cell table texel of `cell`'s bucket (Eq 53): one counted lookup.
vec4 sp_cell_entry(vec3 cell)
{
    float bucket = sp_hash_cell(cell, u_hash_size);
    vec4 entry = texture(u_table, sp_texel_uv(bucket, u_table_size.x, 1.0 / u_table_size));
#if SP_COUNT_LOOKUPS
    g_lookups.x += 1.0;
#endif
    return entry;
}

void sp_visit_cell(vec3 p, vec3 cell)
{
    sp_visit_entry_atoms(p, sp_cell_key(cell), sp_cell_entry(cell), SP_COLLISION_FILTER != 0);
}

#if SP_APPROX == 1 || SP_APPROX == 2
// Defined by ama.glsl / multipole.glsl: the neighbour cell `cell` whose
// table texel is `entry` = (first atom, atoms, first record, records).
void sp_visit_approx_cell(vec3 p, vec3 cell, float key, vec4 entry);

void sp_visit_neighbour(vec3 p, vec3 cell)
{
    sp_visit_approx_cell(p, cell, sp_cell_key(cell), sp_cell_entry(cell));
}
#endif

void sp_for_each_atom(vec3 p)
{
#if SP_HASH_METHOD == 2
    vec3 lo = sp_cell(p - vec3(u_query_radius), u_cell, u_offset);
    vec3 hi = sp_cell(p + vec3(u_query_radius), u_cell, u_offset);
#if SP_APPROX == 1 || SP_APPROX == 2
    vec3 own = sp_cell(p, u_cell, u_offset);
#endif
    // The 8 corner cells; where lo == hi on an axis (cell larger than the
    // box) the corner repeats, and is visited once. Corner i selects hi on
    // axis k where bit k of i is set, taken in float arithmetic (no bit
    // operations in Shader Model 3.0): floor(i 2^-k) mod 2, exact for i < 8.
    for (float i = 0.0; i < 8.0; i += 1.0) {
        vec3 sel = mod(floor(vec3(i) * vec3(1.0, 0.5, 0.25)), 2.0);
        vec3 c = mix(lo, hi, sel);
        if ((sel.x > 0.5 && lo.x == hi.x) || (sel.y > 0.5 && lo.y == hi.y) ||
            (sel.z > 0.5 && lo.z == hi.z))
            continue;
#if SP_APPROX == 1 || SP_APPROX == 2
        if (c == own) sp_visit_cell(p, c);
        else sp_visit_neighbour(p, c);
#else
        sp_visit_cell(p, c);
#endif
    }
#else
    sp_visit_cell(p, sp_cell(p, u_cell, u_offset));
#endif
}
