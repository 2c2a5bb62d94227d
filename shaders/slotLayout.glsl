// Prepended by the loader to every fragment pass (after the #version line):
// where slot s of a slot-indexed texture lives.
//
// Textures are 2^widthLog2 texels wide and a multiple of 4 high. Slots are
// laid out in 4 x 4 tiles of 16 consecutive slots, tiles row by row: a
// rasteriser's block of fragments (llvmpipe shades 4 x 4 blocks, GPUs shade
// 2D warps) then holds consecutive sorted particles, which mostly share a
// cell and so run the same loops, and read neighbouring texels.

uniform int widthLog2;

ivec2 texelOf(uint slot)
{
    uint tile = slot >> 4u;
    uint tileShift = uint(widthLog2) - 2u;
    uint column = ((tile & ((1u << tileShift) - 1u)) << 2u) | (slot & 3u);
    uint row = ((tile >> tileShift) << 2u) | ((slot >> 2u) & 3u);
    return ivec2(int(column), int(row));
}

uint slotOf(ivec2 texel)
{
    uint x = uint(texel.x), y = uint(texel.y);
    uint tile = ((y >> 2u) << (uint(widthLog2) - 2u)) | (x >> 2u);
    return (tile << 4u) | ((y & 3u) << 2u) | (x & 3u);
}

// Row-major layout, for the reordered particles that the neighbour map walks
// slot by slot (cheaper addressing than tiles in its inner loop).
ivec2 rowMajorTexel(uint slot)
{
    return ivec2(int(slot & ((1u << uint(widthLog2)) - 1u)), int(slot >> uint(widthLog2)));
}

