// Pass 2, sort: one compare-exchange step of a bitonic sorting network over
// the (key, index) entries, ping-ponging between two RGBA32UI textures.
//
// The host runs it for blockSize = 2, 4, ..., size and, within each block
// size, for partnerDistance = blockSize / 2, ..., 1. The order is total
// (key high, key low, then index), so the result is the one a stable sort by
// key gives, whatever the network.

uniform usampler2D entries; // RGBA32UI: key high, key low, index, 0
uniform uint partnerDistance;
uniform uint blockSize;

layout(location = 0) out uvec4 sorted;

bool before(uvec4 a, uvec4 b)
{
    if (a.x != b.x) return a.x < b.x;
    if (a.y != b.y) return a.y < b.y;
    return a.z < b.z;
}

void main()
{
    ivec2 texel = ivec2(gl_FragCoord.xy);
    uint slot = slotOf(texel);
    uint partner = slot ^ partnerDistance;
    uvec4 mine = texelFetch(entries, texel, 0);
    uvec4 other = texelFetch(entries, texelOf(partner), 0);
    bool ascending = (slot & blockSize) == 0u;
    bool keepSmaller = (slot < partner) == ascending;
    sorted = (keepSmaller == before(mine, other)) ? mine : other;
}
