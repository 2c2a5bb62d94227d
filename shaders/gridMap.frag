// Pass 1, grid map: the cell key of every particle, paired with its index.
//
// Every slot-indexed texture holds one particle per texel, slot s at
// texelOf(s) (slotLayout.glsl). The host computed each particle's
// integer cell coordinates relative to the domain's local origin (its
// bounding box corner) in double precision; this pass packs them into the
// 64-bit key, fields at the bit positions fieldShift. Slots from
// particleCount up to the power-of-two sort size get the largest key, so they
// sort to the end.
//
// Output (RGBA32UI): key high word, key low word, particle index, 0.

uniform usampler2D cellCoords; // RGBA32UI: cell coordinate of key field 0, 1, 2
uniform uint particleCount;
uniform uvec3 fieldShift;

layout(location = 0) out uvec4 sortEntry;

uvec2 shiftLeft64(uint v, uint s)
{
    if (s == 0u) return uvec2(0u, v);
    if (s >= 32u) return uvec2(v << (s - 32u), 0u);
    return uvec2(v >> (32u - s), v << s);
}

void main()
{
    ivec2 texel = ivec2(gl_FragCoord.xy);
    uint slot = slotOf(texel);
    if (slot >= particleCount) {
        sortEntry = uvec4(0xFFFFFFFFu, 0xFFFFFFFFu, slot, 0u);
        return;
    }
    uvec4 c = texelFetch(cellCoords, texel, 0);
    uvec2 key = shiftLeft64(c.x, fieldShift.x) | shiftLeft64(c.y, fieldShift.y) |
                shiftLeft64(c.z, fieldShift.z);
    sortEntry = uvec4(key, slot, 0u);
}
