// Pass 3, cell ranges: for every occupied cell, the sorted slots of the
// particles in each row of its stencil.
//
// Cells along key field 0 are adjacent in key order, so each stencil row (up
// to three cells) is one range of sorted slots, [lowerBound(key + rowLow[i]),
// lowerBound(key + rowHigh[i])), found by binary search over the sorted
// keys. Only the first slot of each cell does the searches; the other slots
// write zeros. Row i's begin and end are components 2i and 2i+1 of the five
// outputs taken as one array of 20.

uniform usampler2D entries; // sorted RGBA32UI: key high, key low, index, 0
uniform uint particleCount;
uniform int rowCount;
uniform uvec2 rowLow[9];  // 64-bit two's complement offsets (high, low)
uniform uvec2 rowHigh[9];

layout(location = 0) out uvec4 ranges0;
layout(location = 1) out uvec4 ranges1;
layout(location = 2) out uvec4 ranges2;
layout(location = 3) out uvec4 ranges3;
layout(location = 4) out uvec4 ranges4;

uvec2 keyAt(uint slot) { return texelFetch(entries, texelOf(slot), 0).xy; }

bool less64(uvec2 a, uvec2 b) { return a.x < b.x || (a.x == b.x && a.y < b.y); }

uvec2 add64(uvec2 a, uvec2 b)
{
    uint low = a.y + b.y;
    return uvec2(a.x + b.x + (low < a.y ? 1u : 0u), low);
}

uint lowerBound(uvec2 key, uint first)
{
    uint lo = first, hi = particleCount;
    while (lo < hi) {
        uint mid = lo + ((hi - lo) >> 1);
        if (less64(keyAt(mid), key))
            lo = mid + 1u;
        else
            hi = mid;
    }
    return lo;
}

void main()
{
    ivec2 texel = ivec2(gl_FragCoord.xy);
    uint slot = slotOf(texel);
    uint r[20];
    for (int i = 0; i < 20; ++i) r[i] = 0u;
    if (slot < particleCount) {
        uvec2 key = keyAt(slot);
        if (slot == 0u || keyAt(slot - 1u) != key) {
            for (int i = 0; i < rowCount; ++i) {
                uint begin = lowerBound(add64(key, rowLow[i]), 0u);
                r[2 * i] = begin;
                r[2 * i + 1] = lowerBound(add64(key, rowHigh[i]), begin);
            }
        }
    }
    ranges0 = uvec4(r[0], r[1], r[2], r[3]);
    ranges1 = uvec4(r[4], r[5], r[6], r[7]);
    ranges2 = uvec4(r[8], r[9], r[10], r[11]);
    ranges3 = uvec4(r[12], r[13], r[14], r[15]);
    ranges4 = uvec4(r[16], r[17], r[18], r[19]);
}
