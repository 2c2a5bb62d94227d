// Pass 2, sort: compare-exchange steps of a bitonic sorting network over the
// (key, index) entries, ping-ponging between two RGBA32UI textures.
//
// The host runs the network for blockSize = 2, 4, ..., size and, within
// each block size, for partner distances blockSize / 2, ..., 1. One draw does
// one step, or two consecutive steps (d, then d / 2) when twoSteps is set:
// the fragment then fetches the four entries slot ^ {0, d/2, d, d + d/2}
// and runs both steps for its own slot, halving the draws and the writes.
// (bitonicTile.frag does the steps 8, 4, 2, 1.) The order is total (key
// high, key low, then index), so the result is the one a stable sort by key
// gives, whatever the network.

uniform usampler2D entries; // RGBA32UI: key high, key low, index, 0
uniform uint partnerDistance;
uniform uint blockSize;
uniform bool twoSteps;

layout(location = 0) out uvec4 sorted;

bool before(uvec4 a, uvec4 b)
{
    if (a.x != b.x) return a.x < b.x;
    if (a.y != b.y) return a.y < b.y;
    return a.z < b.z;
}

/* The entry that position `lower` (the pair's lower slot or not) keeps. */
uvec4 keep(uvec4 mine, uvec4 other, bool lower, bool ascending)
{
    return ((lower == ascending) == before(mine, other)) ? mine : other;
}

void main()
{
    ivec2 texel = ivec2(gl_FragCoord.xy);
    uint slot = slotOf(texel);
    uint d = partnerDistance;
    bool ascending = (slot & blockSize) == 0u;
    uvec4 mine = texelFetch(entries, texel, 0);
    uvec4 other = texelFetch(entries, texelOf(slot ^ d), 0);
    bool lower = (slot & d) == 0u;
    if (!twoSteps) {
        sorted = keep(mine, other, lower, ascending);
        return;
    }
    /* step d for this slot and for slot ^ (d / 2), then step d / 2 */
    uint h = d >> 1u;
    uvec4 mineH = texelFetch(entries, texelOf(slot ^ h), 0);
    uvec4 otherH = texelFetch(entries, texelOf(slot ^ h ^ d), 0);
    uvec4 a = keep(mine, other, lower, ascending);
    uvec4 b = keep(mineH, otherH, lower, ascending); /* slot ^ h has the same bit d */
    sorted = keep(a, b, (slot & h) == 0u, ascending);
}
