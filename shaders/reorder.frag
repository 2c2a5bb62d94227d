// Pass 4, reorder: gathers every particle's in-cell position into sorted
// (cell) order, so the neighbour map reads neighbouring particles from
// neighbouring texels (about 3x faster on llvmpipe than reading them in the
// caller's order).
//
// The host stored each particle's position relative to its own cell, in
// units of the cell edge, field by field: (f0 + (c0 mod 4), f1, f2) where
// f in [0, 1) and c0 is the cell coordinate of key field 0. Precision thus
// depends on the cell size only, not on where the data sits.
//
// Output (RGBA32UI): the three floats' bits and the particle index, slots in
// row-major order (rowMajorTexel), which the neighbour map walks linearly.
// With point sets or masks (filtered) also the particle's roles: the
// candidate sets it queries and its own set bit as a candidate; with
// per-particle radii (perParticle) its (R / h)^2, the offsets' fourth
// component: RGBA32UI (queries, own bit, (R / h)^2 bits, 0), read with the
// particle's position by the neighbour map.

uniform usampler2D entries; // sorted RGBA32UI: key high, key low, index, 0
uniform sampler2D offsets;  // RGBA32F in the caller's order
uniform usampler2D roles;   // RG32UI in the caller's order (filtered only)
uniform uint particleCount;
uniform bool filtered;
uniform bool perParticle;

layout(location = 0) out uvec4 particle;
layout(location = 1) out uvec4 particleRoles;

void main()
{
    ivec2 texel = ivec2(gl_FragCoord.xy);
    uint slot = (uint(texel.y) << uint(widthLog2)) | uint(texel.x); /* row-major output */
    if (slot >= particleCount) {
        particle = uvec4(0u);
        particleRoles = uvec4(0u);
        return;
    }
    uint index = texelFetch(entries, texelOf(slot), 0).z;
    vec4 f = texelFetch(offsets, texelOf(index), 0);
    particle = uvec4(floatBitsToUint(f.xyz), index);
    uvec2 r = filtered ? texelFetch(roles, texelOf(index), 0).xy : uvec2(0u);
    particleRoles = uvec4(r, perParticle ? floatBitsToUint(f.w) : 0u, 0u);
}
