// Pass 2b, sort: the last four compare-exchange steps of a bitonic merge
// stage (partner distances 8, 4, 2, 1) in one pass, for block sizes >= 16.
// Those steps stay inside a 4 x 4 tile of 16 consecutive slots
// (slotLayout.glsl), so each fragment fetches its tile and runs the steps
// itself. Entries are held relative to the fragment's own slot: local k is
// slot ^ k, so a step's partners are k and k + d for k < d, whatever the
// slot, and the fragment only needs local [0, 2d) before step d: 15
// compare-selects instead of four passes.

uniform usampler2D entries; // RGBA32UI: key high, key low, index, 0
uniform uint blockSize;

layout(location = 0) out uvec4 sorted;

bool before(uvec4 a, uvec4 b)
{
    if (a.x != b.x) return a.x < b.x;
    if (a.y != b.y) return a.y < b.y;
    return a.z < b.z;
}

/* Local a (index ka) keeps the min or the max of (a, b), partners at
 * distance d. Written out: dynamically indexed arrays are slow on llvmpipe. */
#define STEP(a, b, ka, d) a = (((((p ^ ka) & d) == 0u) == ascending) == before(a, b)) ? a : b

void main()
{
    ivec2 texel = ivec2(gl_FragCoord.xy);
    uint slot = slotOf(texel);
    bool ascending = (slot & blockSize) == 0u;
    uint p = slot & 15u;
    uvec4 e0 = texelFetch(entries, texelOf(slot ^ 0u), 0);
    uvec4 e1 = texelFetch(entries, texelOf(slot ^ 1u), 0);
    uvec4 e2 = texelFetch(entries, texelOf(slot ^ 2u), 0);
    uvec4 e3 = texelFetch(entries, texelOf(slot ^ 3u), 0);
    uvec4 e4 = texelFetch(entries, texelOf(slot ^ 4u), 0);
    uvec4 e5 = texelFetch(entries, texelOf(slot ^ 5u), 0);
    uvec4 e6 = texelFetch(entries, texelOf(slot ^ 6u), 0);
    uvec4 e7 = texelFetch(entries, texelOf(slot ^ 7u), 0);
    uvec4 e8 = texelFetch(entries, texelOf(slot ^ 8u), 0);
    uvec4 e9 = texelFetch(entries, texelOf(slot ^ 9u), 0);
    uvec4 e10 = texelFetch(entries, texelOf(slot ^ 10u), 0);
    uvec4 e11 = texelFetch(entries, texelOf(slot ^ 11u), 0);
    uvec4 e12 = texelFetch(entries, texelOf(slot ^ 12u), 0);
    uvec4 e13 = texelFetch(entries, texelOf(slot ^ 13u), 0);
    uvec4 e14 = texelFetch(entries, texelOf(slot ^ 14u), 0);
    uvec4 e15 = texelFetch(entries, texelOf(slot ^ 15u), 0);
    STEP(e0, e8, 0u, 8u);
    STEP(e1, e9, 1u, 8u);
    STEP(e2, e10, 2u, 8u);
    STEP(e3, e11, 3u, 8u);
    STEP(e4, e12, 4u, 8u);
    STEP(e5, e13, 5u, 8u);
    STEP(e6, e14, 6u, 8u);
    STEP(e7, e15, 7u, 8u);
    STEP(e0, e4, 0u, 4u);
    STEP(e1, e5, 1u, 4u);
    STEP(e2, e6, 2u, 4u);
    STEP(e3, e7, 3u, 4u);
    STEP(e0, e2, 0u, 2u);
    STEP(e1, e3, 1u, 2u);
    STEP(e0, e1, 0u, 1u);
    sorted = e0;
}
