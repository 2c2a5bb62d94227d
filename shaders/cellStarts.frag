// Pass 3 (dense key space), cell ranges: for every cell key k of the grid,
// the first sorted slot whose key is >= k, by binary search over the sorted
// keys. The particles of cell k then occupy slots [start(k), start(k + 1)),
// and a stencil row of three cells along key field 0 is the one range
// [start(k - 1), start(k + 2)): the neighbour map needs two fetches per row
// and no search. Used when the key space is at most a few times N (an SPH
// domain filled with fluid); cellRanges.frag handles sparse domains.
//
// Output (R32UI), one texel per key, 2^tableWidthLog2 keys per row.

uniform usampler2D entries; // sorted RGBA32UI: key high, key low, index, 0
uniform uint particleCount;
uniform int tableWidthLog2;
uniform uint tableSize;

layout(location = 0) out uint start;

bool less64(uvec2 a, uvec2 b) { return a.x < b.x || (a.x == b.x && a.y < b.y); }

void main()
{
    ivec2 texel = ivec2(gl_FragCoord.xy);
    uint key = (uint(texel.y) << uint(tableWidthLog2)) | uint(texel.x);
    if (key >= tableSize) {
        start = particleCount;
        return;
    }
    uint lo = 0u, hi = particleCount;
    while (lo < hi) {
        uint mid = lo + ((hi - lo) >> 1);
        uvec2 k = texelFetch(entries, texelOf(mid), 0).xy;
        if (less64(k, uvec2(0u, key)))
            lo = mid + 1u;
        else
            hi = mid;
    }
    start = lo;
}
