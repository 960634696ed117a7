// cell_records.glsl - the per-cell records of 3.8 (csrc/approx.c):
// record r is the 6 texels 6r .. 6r + 5 of u_records,
//   0 (grid cell centre xyz, cell key)   1 (average velocity xyz, atom count)
//   2 (expansion centre o xyz, rho)      3 (M00, M10, Re M11, Im M11)
//   4 (M20, Re M21, Im M21, Re M22)      5 (Im M22, sphere radius, cells, 0)
// and a bucket's records are found through the z, w of its table texel
// (first record, records), uploaded by sp_surface_set_hash in approx modes.
#ifndef SP_CELL_RECORDS_GLSL
#define SP_CELL_RECORDS_GLSL
#if SP_APPROX == 1 || SP_APPROX == 2

uniform sampler2D u_records;
uniform vec2 u_records_size;
uniform float u_cells_merged;   // 1: one record per bucket (colliding grid cells merged)

vec4 sp_record_texel(float record, float k)
{
#if SP_COUNT_LOOKUPS
    g_lookups.z += 1.0;
#endif
    return texture(u_records, sp_texel_uv(record * 6.0 + k, u_records_size.x, 1.0 / u_records_size));
}

// The record of the grid cell with `key` among the bucket's (entry.zw), by
// the key in its texel 0; merged records: the bucket's one, unchecked.
// Returns -1 when the cell has no atoms; t0: the record's texel 0 (not read,
// and 0, for merged records).
float sp_find_record(float key, vec4 entry, out vec4 t0)
{
    t0 = vec4(0.0);
    if (u_cells_merged > 0.5) return entry.w > 0.0 ? entry.z : -1.0;
    for (float k = 0.0; k < entry.w; k += 1.0) {
        t0 = sp_record_texel(entry.z + k, 0.0);
        if (t0.w == key) return entry.z + k;
    }
    return -1.0;
}

#endif
#endif
