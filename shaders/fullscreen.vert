// Vertex stage of every pass: one triangle that covers the whole viewport,
// made from gl_VertexID (draw 3 vertices with an empty vertex array).
void main()
{
    vec2 corner = vec2(float((gl_VertexID & 1) << 2) - 1.0, float((gl_VertexID & 2) << 1) - 1.0);
    gl_Position = vec4(corner, 0.0, 1.0);
}
