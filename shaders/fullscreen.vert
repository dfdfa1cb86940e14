// fullscreen.vert — one triangle that covers the viewport (no vertex buffer: gl_VertexID).
// Every pass of the viewer is a per-texel function of gl_FragCoord; see the .frag files.
// Not prefixed with common.glsl (vertex stage); the loader adds only the #version line.
precision highp float;

void main() {
    // (-1,-1), (3,-1), (-1,3): the triangle's inside covers the [-1, 1]² clip square exactly once.
    vec2 p = vec2(float((gl_VertexID & 1) << 2) - 1.0, float((gl_VertexID & 2) << 1) - 1.0);
    gl_Position = vec4(p, 0.0, 1.0);
}
