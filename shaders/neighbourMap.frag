// Pass 5, neighbour map: for the particle in every sorted slot, the indices
// of its neighbours, in Zhao's layout of one row of K entries per particle.
//
// One draw writes ranks [firstRank, firstRank + 28) of the row into seven
// RGBA32UI attachments; the host draws ceil(K / 28) times if needed. A later
// draw skips the particles whose earlier draws held all their candidates,
// and resumes the others just after the candidate of rank firstRank - 1,
// whose slot the previous draw (previousMeta) recorded. The candidates are
// the particles of the stencil rows, visited in sorted order; a row's slots
// come from the dense cell-start table (denseTable, cellStarts.frag) or from
// the per-cell ranges (cellRanges.frag). The squared distance is computed in
// float in units of the cell edge from in-cell positions:
//   d2 <= bandLow             a neighbour,
//   bandLow < d2 <= bandHigh  a candidate the host re-decides in double (its
//                             bit in the band mask is set),
//   d2 > bandHigh             not a neighbour.
// The band is wider than the float error, so every decision is exact once
// the host has re-decided the band. meta holds the particle's own index, its
// number of candidates (neighbours plus band; more than K means the row is
// incomplete and the host completes it), this draw's band mask and the slot
// of its last candidate (where the next draw resumes).
//
// With point sets or masks (filtered), a candidate within bandHigh enters the
// row only if the pair is active in at least one direction (particleRoles:
// the sets a particle queries, its own set bit as a candidate), so the rows
// stay symmetric; the host takes each direction from them.
//
// With per-particle radii (perParticle: smoothing lengths, one level's
// search), each particle's (R / h)^2 comes with its roles (particleRoles.z)
// and a pair's band is max(R_i, R_j)^2 +- bandTol instead of r^2's: the rows
// then hold the pairs within the larger R of their ends, which the host
// re-decides in double as for r (its long rows too, so rows stay symmetric).

uniform usampler2D entries;   // sorted RGBA32UI: key high, key low, index, 0
uniform usampler2D particles; // reordered RGBA32UI, row-major: in-cell position bits, index
uniform usampler2D ranges0;
uniform usampler2D ranges1;
uniform usampler2D ranges2;
uniform usampler2D ranges3;
uniform usampler2D ranges4;
uniform uint particleCount;
uniform usampler2D cellStarts; // R32UI, dense mode
uniform usampler2D previousMeta; // meta of the previous draw, for later draws
uniform usampler2D particleRoles; // RGBA32UI, row-major like particles: roles (filtered),
                                  // (R / h)^2 bits (perParticle)
uniform bool filtered;
uniform bool perParticle;
uniform float bandTol;
uniform bool denseTable;
uniform int tableWidthLog2;
uniform uint tableSize;
uniform int rowCount;
uniform uvec2 rowLow[25];  // 64-bit key offsets (high, low) of each row's first cell
uniform uvec2 rowHigh[25]; // ... and one past its last cell
uniform ivec2 rowCell[25]; // cell offset of row i along key fields 1 and 2
uniform float wrap;        // field 0 carries its cell coordinate modulo wrap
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

bool less64(uvec2 a, uvec2 b) { return a.x < b.x || (a.x == b.x && a.y < b.y); }

uvec2 add64(uvec2 a, uvec2 b)
{
    uint low = a.y + b.y;
    return uvec2(a.x + b.x + (low < a.y ? 1u : 0u), low);
}

uint tableStart(uvec2 key)
{
    if (key.x != 0u || key.y >= tableSize) return particleCount;
    uint mask = (1u << uint(tableWidthLog2)) - 1u;
    return texelFetch(cellStarts, ivec2(key.y & mask, key.y >> uint(tableWidthLog2)), 0).x;
}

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

/* Sets component k of the 28 entries f0..f6 to v (k >= 28: no change). Only
 * constant indexing: dynamically indexed arrays are slow on llvmpipe. */
#define PUT(f, base) f = (f & ~sel(k, base)) | (uvec4(v) & sel(k, base))
uvec4 sel(uint k, uint base)
{
    return uvec4(0u) - uvec4(equal(uvec4(k), uvec4(base, base + 1u, base + 2u, base + 3u)));
}

uvec2 rowRange(uvec2 key, int row, uint slot)
{
    if (denseTable)
        return uvec2(tableStart(add64(key, rowLow[row])), tableStart(add64(key, rowHigh[row])));
    ivec2 first = texelOf(cellStart(key, slot));
    uvec4 r;
    switch (row >> 1) {
    case 0: r = texelFetch(ranges0, first, 0); break;
    case 1: r = texelFetch(ranges1, first, 0); break;
    case 2: r = texelFetch(ranges2, first, 0); break;
    case 3: r = texelFetch(ranges3, first, 0); break;
    default: r = texelFetch(ranges4, first, 0); break;
    }
    return (row & 1) == 0 ? r.xy : r.zw;
}

void main()
{
    ivec2 texel = ivec2(gl_FragCoord.xy);
    uint slot = slotOf(texel);
    uvec4 f0 = uvec4(0u), f1 = uvec4(0u), f2 = uvec4(0u), f3 = uvec4(0u), f4 = uvec4(0u),
          f5 = uvec4(0u), f6 = uvec4(0u);
    uvec4 info = uvec4(0u);
    bool done = slot >= particleCount;
    uint resume = 0xFFFFFFFFu;
    if (!done && firstRank > 0u) {
        uvec4 previous = texelFetch(previousMeta, texel, 0);
        info = uvec4(previous.x, previous.y, 0u, 0xFFFFFFFFu);
        resume = previous.w;
        done = previous.y <= firstRank; /* all candidates were in earlier draws */
    }
    if (!done) {
        uvec2 key = texelFetch(entries, texel, 0).xy;
        uvec4 me = texelFetch(particles, rowMajorTexel(slot), 0);
        vec3 p = uintBitsToFloat(me.xyz);
        bool roles = filtered || perParticle;
        uvec4 myRoles = roles ? texelFetch(particleRoles, rowMajorTexel(slot), 0) : uvec4(0u);
        float myR2 = uintBitsToFloat(myRoles.z);
        uint total = firstRank, mask = 0u, last = 0xFFFFFFFFu;
        bool seeking = firstRank > 0u; /* looking for the resume slot */
        bool full = false;             /* a later draw has all its 28 ranks */
        for (int row = 0; row < rowCount && !full; ++row) {
            uvec2 range = rowRange(key, row, slot);
            if (seeking) {
                if (resume < range.x || resume >= range.y) continue;
                range.x = resume + 1u;
                seeking = false;
            }
            vec2 cell = vec2(rowCell[row]);
            for (uint j = range.x; j < range.y && !full; ++j) {
                if (j == slot) continue;
                uvec4 other = texelFetch(particles, rowMajorTexel(j), 0);
                vec3 q = uintBitsToFloat(other.xyz);
                float dx = q.x - p.x; /* cell offset + in-cell offset, modulo wrap */
                dx = dx >= 0.5 * wrap ? dx - wrap : (dx < -0.5 * wrap ? dx + wrap : dx);
                float dy = cell.x + (q.y - p.y);
                float dz = cell.y + (q.z - p.z);
                float d2 = dx * dx + dy * dy + dz * dz;
                if (d2 <= bandHigh) {
                    float low = bandLow;
                    /* roles and R after the distance: few fetches */
                    uvec4 o = roles ? texelFetch(particleRoles, rowMajorTexel(j), 0) : uvec4(0u);
                    if (perParticle) { /* the pair's own band, within the cap's */
                        float r2 = max(myR2, uintBitsToFloat(o.z));
                        if (d2 > r2 + bandTol) continue;
                        low = r2 - bandTol;
                    }
                    if (filtered && ((myRoles.x & o.y) | (o.x & myRoles.y)) == 0u) continue;
                    uint k = total - firstRank;
                    if (k < 28u) {
                        uint v = other.w;
                        PUT(f0, 0u);
                        PUT(f1, 4u);
                        PUT(f2, 8u);
                        PUT(f3, 12u);
                        PUT(f4, 16u);
                        PUT(f5, 20u);
                        PUT(f6, 24u);
                        if (d2 > low) mask |= 1u << k;
                        if (k == 27u) last = j;
                    }
                    total += 1u;
                    full = firstRank > 0u && k >= 27u;
                }
            }
        }
        if (firstRank == 0u) info.y = total; /* later draws keep draw 0's count */
        info = uvec4(me.w, info.y, mask, last);
    }
    indices0 = f0;
    indices1 = f1;
    indices2 = f2;
    indices3 = f3;
    indices4 = f4;
    indices5 = f5;
    indices6 = f6;
    meta = info;
}
