// bench_atom_lookups.frag - the constraint pass' lookups and nothing else
// (harness/surfpart_study/bench/lookups.py). Each fragment reads its particle's position,
// then walks the spatial hash exactly as constraint.frag does (atom_lookup.glsl:
// one hash cell lookup, then the atom attribute lookups in the velocity and
// position pools, with the same collision filter), but its sp_visit_atom
// only sums what it read: no kernel, no Eq 36. With an empty hash it makes
// the hash cell lookup alone. The difference of the two passes is the cost
// of the atom attribute lookups in the real access pattern.
#include "hash.glsl"
#include "particle_state.glsl"
#include "atom_lookup.glsl"

uniform sampler2D u_position;   // xyz position, w status

out vec4 o_sum;

vec4 g_sum;

void sp_visit_atom(vec3 p, vec3 a, vec3 v)
{
    g_sum += vec4(a + v, 1.0);
}

void main()
{
    float index = sp_fragment_index(gl_FragCoord.xy);
    if (index >= u_count) {
        o_sum = vec4(0.0);
        return;
    }
    vec3 p = texture(u_position, sp_fragment_uv(gl_FragCoord.xy)).xyz;
    g_sum = vec4(0.0);
    sp_for_each_atom(p);
    o_sum = g_sum;
}
