// repulsion_eq47.glsl - the repulsion velocity of Eq 47 from a particle's
// force sum, shared by the scatter path's read-back pass
// (repulsion_integrate.frag) and the gather pass (repulsion_gather.frag):
//   P_rep <- (P_rep + f dt) max(0, 1 - damping dt)      (damping: 3.3.2)
// with the component along the surface normal removed (SP_TANGENTIAL 1,
// DEVIATIONS N-REF-6) and |P_rep| clamped to the repulsion limit
// u_max_speed (SP_SPEED_LIMIT 1, DEVIATIONS N-NEIGH-3).
uniform float u_dt;
uniform float u_damping;
uniform float u_max_speed;       // the repulsion limit: |P_rep| <= u_max_speed
#ifndef SP_TANGENTIAL
#define SP_TANGENTIAL 1
#endif
#ifndef SP_SPEED_LIMIT
#define SP_SPEED_LIMIT 1
#endif

// prev: the stored P_rep; f: the force of Eq 46; n: the unit surface normal
vec3 sp_repulsion_eq47(vec3 prev, vec3 f, vec3 n)
{
    vec3 P = (prev + f * u_dt) * max(0.0, 1.0 - u_damping * u_dt);   // Eq 47
#if SP_TANGENTIAL
    P -= dot(P, n) * n;
#endif
#if SP_SPEED_LIMIT
    float speed = length(P);
    if (speed > u_max_speed) P *= u_max_speed / speed;   // DEVIATIONS N-NEIGH-3
#endif
    return P;
}
