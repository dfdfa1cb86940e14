// rects.vert — axis-aligned rectangles given in target pixels (two triangles each, from a vertex
// buffer): the metal tiles of the page (shade.frag) and the page's footprint on the canvas
// (present.frag). aPos: x, y in pixels from the target's top-left; uTopDown: true for the canvas
// (GL's row 0 is its bottom), false for page textures (their row 0, the top of the page, is GL
// row 0). vTexel: the page texel position of aPos for present.frag — (aPos − uOffset)/uScale, an
// affine map, so its interpolation is exact at every pixel centre.
// Not prefixed with common.glsl (vertex stage); the loader adds only the #version line.
precision highp float;

in vec2 aPos;
uniform vec2 uTargetSize;
uniform bool uTopDown;
uniform vec2 uOffset;   // present: canvas pixels from the canvas's top-left to the page's top-left
uniform float uScale;   // present: canvas pixels per texel
out vec2 vTexel;

void main() {
    vTexel = (aPos - uOffset) / uScale;
    vec2 clip = aPos / uTargetSize * 2.0 - 1.0;
    if (uTopDown) clip.y = -clip.y;
    gl_Position = vec4(clip, 0.0, 1.0);
}
