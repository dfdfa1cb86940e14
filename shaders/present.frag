// present.frag — the encoded page (shade.frag's RGBA8 proof, one texel per layer texel) placed on
// the canvas, docs/viewer.md "Renderer": canvas pixel (x, y_top) shows the page around texel
// position vTexel = ((x + ½ − offset.x)/scale, (y_top + ½ − offset.y)/scale) (rects.vert):
//   scale 1 (integer offset)  the texel itself (texelFetch): the canvas is the proof, bit for bit;
//   scale > 1 (magnified)     bilinear between the four nearest texels (hardware LINEAR, clamp to
//                             edge: 8-bit textures filter cheaply even on a CPU rasteriser);
//   scale < 1 (minified)      the box average of the texels the pixel covers, each weighted by its
//                             overlap (environment._area_weights' rule, per axis).
// Only rectangles inside the page are drawn (the surround is cleared to the background colour).
// Filtering is on the encoded values, as any image viewer scales.

uniform sampler2D uPage;       // W × H RGBA8, row 0 = the top of the page
uniform ivec2 uPageSize;
uniform float uScale;          // canvas pixels per texel (also used by rects.vert)
uniform int uMode;             // 0 exact, 1 magnify, 2 minify

in vec2 vTexel;
out vec4 fragColor;

// One axis of the minifying box: the overlap of texel j with [e0, e1).
float overlap(float e0, float e1, int j) {
    return max(0.0, min(e1, float(j + 1)) - max(e0, float(j)));
}

void main() {
    vec2 size = vec2(uPageSize);
    if (uMode == 0) {
        fragColor = vec4(texelFetch(uPage, ivec2(vTexel), 0).rgb, 1.0);
    } else if (uMode == 1) {
        fragColor = vec4(textureLod(uPage, vTexel / size, 0.0).rgb, 1.0);
    } else {
        float half_ = 0.5 / uScale;  // the pixel's footprint [pos − ½/s, pos + ½/s) in texels
        vec2 e0 = max(vTexel - half_, vec2(0.0));
        vec2 e1 = min(vTexel + half_, size);
        ivec2 lo = ivec2(floor(e0));
        ivec2 hi = min(ivec2(ceil(e1)) - 1, uPageSize - 1);
        vec3 acc = vec3(0.0);
        float wsum = 0.0;
        for (int j = lo.y; j <= hi.y; ++j) {
            float wy = overlap(e0.y, e1.y, j);
            for (int i = lo.x; i <= hi.x; ++i) {
                float w = wy * overlap(e0.x, e1.x, i);
                acc += w * texelFetch(uPage, ivec2(i, j), 0).rgb;
                wsum += w;
            }
        }
        fragColor = vec4(acc / wsum, 1.0);
    }
}
