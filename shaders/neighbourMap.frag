// Pass 5, neighbour map: for the particle in every sorted slot, the indices
// of its neighbours, in Zhao's layout of one row of K entries per particle.
//
// One draw writes ranks [firstRank, firstRank + 28) of the row into seven
// RGBA32UI attachments; the host draws ceil(K / 28) times if needed. The
// candidates are the particles of the stencil rows found by the cell-ranges
// pass, visited in sorted order. The squared distance is computed in float in
// units of the cell edge from in-cell positions:
//   d2 <= bandLow             a neighbour,
//   bandLow < d2 <= bandHigh  a candidate the host re-decides in double (its
//                             bit in the band mask is set),
//   d2 > bandHigh             not a neighbour.
// The band is wider than the float error, so every decision is exact once
// the host has re-decided the band. meta holds the particle's own index, its
// number of candidates (neighbours plus band; more than K means the row is
// incomplete and the host completes it), this draw's band mask and the
// particle's number of band candidates.

uniform usampler2D entries;   // sorted RGBA32UI: key high, key low, index, 0
uniform usampler2D particles; // reordered RGBA32UI: float bits of the in-cell position, index
uniform usampler2D ranges0;
uniform usampler2D ranges1;
uniform usampler2D ranges2;
uniform usampler2D ranges3;
uniform usampler2D ranges4;
uniform int widthLog2;
uniform uint particleCount;
uniform int rowCount;
uniform ivec2 rowCell[9]; // cell offset of row i along key fields 1 and 2
uniform float bandLow;
uniform float bandHigh;
uniform uint firstRank;

layout(location = 0) out uvec4 indices0;
layout(location = 1) out uvec4 indices1;
layout(location = 2) out uvec4 indices2;
layout(location = 3) out uvec4 indices3;
layout(location = 4) out uvec4 indices4;
layout(location = 5) out uvec4 indices5;
layout(location = 6) out uvec4 indices6;
layout(location = 7) out uvec4 meta;

ivec2 texelOf(uint slot)
{
    return ivec2(slot & ((1u << uint(widthLog2)) - 1u), slot >> uint(widthLog2));
}

bool less64(uvec2 a, uvec2 b) { return a.x < b.x || (a.x == b.x && a.y < b.y); }

uint cellStart(uvec2 key, uint last)
{
    uint lo = 0u, hi = last;
    while (lo < hi) {
        uint mid = lo + ((hi - lo) >> 1);
        if (less64(texelFetch(entries, texelOf(mid), 0).xy, key))
            lo = mid + 1u;
        else
            hi = mid;
    }
    return lo;
}

void main()
{
    ivec2 texel = ivec2(gl_FragCoord.xy);
    uint slot = (uint(texel.y) << uint(widthLog2)) | uint(texel.x);
    uint found[28];
    for (int i = 0; i < 28; ++i) found[i] = 0u;
    uvec4 info = uvec4(0u);
    if (slot < particleCount) {
        uvec2 key = texelFetch(entries, texel, 0).xy;
        ivec2 first = texelOf(cellStart(key, slot));
        uvec4 range[5];
        range[0] = texelFetch(ranges0, first, 0);
        range[1] = texelFetch(ranges1, first, 0);
        range[2] = texelFetch(ranges2, first, 0);
        range[3] = texelFetch(ranges3, first, 0);
        range[4] = texelFetch(ranges4, first, 0);
        uvec4 me = texelFetch(particles, texel, 0);
        vec3 p = uintBitsToFloat(me.xyz);
        uint total = 0u, band = 0u, mask = 0u;
        for (int row = 0; row < rowCount; ++row) {
            uint begin = range[row >> 1][(row & 1) * 2];
            uint end = range[row >> 1][(row & 1) * 2 + 1];
            vec2 cell = vec2(rowCell[row]);
            for (uint j = begin; j < end; ++j) {
                if (j == slot) continue;
                uvec4 other = texelFetch(particles, texelOf(j), 0);
                vec3 q = uintBitsToFloat(other.xyz);
                float dx = q.x - p.x;
                dx = dx >= 2.0 ? dx - 4.0 : (dx < -2.0 ? dx + 4.0 : dx);
                float dy = cell.x + (q.y - p.y);
                float dz = cell.y + (q.z - p.z);
                float d2 = dx * dx + dy * dy + dz * dz;
                if (d2 <= bandHigh) {
                    uint k = total - firstRank;
                    bool inBand = d2 > bandLow;
                    if (k < 28u) {
                        found[k] = other.w;
                        if (inBand) mask |= 1u << k;
                    }
                    band += inBand ? 1u : 0u;
                    total += 1u;
                }
            }
        }
        info = uvec4(me.w, total, mask, band);
    }
    indices0 = uvec4(found[0], found[1], found[2], found[3]);
    indices1 = uvec4(found[4], found[5], found[6], found[7]);
    indices2 = uvec4(found[8], found[9], found[10], found[11]);
    indices3 = uvec4(found[12], found[13], found[14], found[15]);
    indices4 = uvec4(found[16], found[17], found[18], found[19]);
    indices5 = uvec4(found[20], found[21], found[22], found[23]);
    indices6 = uvec4(found[24], found[25], found[26], found[27]);
    meta = uvec4(info);
}
