// bloom.frag — the glare of light above display white, inkproof/color/bloom.py bloom() on the GPU,
// one term of its sum at a time (docs/model.md §Bloom; Spencer et al. 1995):
//
//   uMode 0  area resample of the capped excess: out(i, j) = the box average (cv2.INTER_AREA's
//            overlap weights, bloom._gaussian's downsample) over the source texels that output
//            texel (i, j) covers of e(p) = rgb⁺(p) · max(Y − 1, 0) / Y, scaled down to at most
//            BLOOM_MAX_EXCESS display white (bloom.excess_over_white + the cap in bloom.bloom);
//            rgb⁺ = max(rgb, 0) of the linear page (shade.frag uPass 1) — for the finest term;
//            the coarser terms are area-resampled from the finest term's excess image (uExcess
//            false: an area average of area averages, which moves a halo by < 1e-3 of its light
//            where the sizes do not divide).
//   uMode 2  the weighted sum of the three blurred terms at the finest term's size: w₀·term₀ +
//            Σ wᵢ · INTER_LINEAR(termᵢ) (bilinear twice for the coarse terms instead of once to the
//            page: they are smooth over many texels, so it changes them by float rounding only).
//   uMode 1  one axis of cv2.GaussianBlur(small, σ, BORDER_REFLECT): Σ_k w_k · src(x + k·axis),
//            w the kernel cv2.getGaussianKernel gives for this σ (renderer.js, folded onto the
//            reflection period when the kernel is longer than the image), out-of-range indices
//            reflected (fedcba|abcdef, repeated).
//
// shade.frag uPass 2 then upsamples each term bilinearly (cv2.INTER_LINEAR), sums them with
// BLOOM_WEIGHTS and adds s·(spread − excess) before the clamp. The one step of bloom.bloom not done
// here is its rescale of the spread to the excess's exact total (a < 1 % correction for what the
// reflecting borders and the resampling move; measured in tests/test_web_parity.py's tolerance).

uniform sampler2D uSrc;        // mode 0: the linear page (W × H); mode 1: the term's small image
uniform ivec2 uSrcSize;
uniform vec2 uScale;           // mode 0: source texels per output texel (W / w, H / h)
uniform vec3 uLumRow;          // bloom.display_luminance_row: Y (display white = 1) of display RGB
uniform float uMaxExcess;      // bloom.BLOOM_MAX_EXCESS
uniform int uMode;
uniform ivec2 uAxis;           // mode 1: (1, 0) along rows, (0, 1) along columns
uniform int uRadius;           // mode 1: taps −uRadius … uRadius (≤ 64)
uniform vec4 uWeights[33];     // mode 1: w[k + uRadius] at [(k + uRadius) / 4][(k + uRadius) % 4]
uniform bool uExcess;          // mode 0: the source is the linear page (take its excess), else an excess image
uniform sampler2D uSrc1;       // mode 2: terms 1 and 2 (uSrc: term 0, the output's size)
uniform sampler2D uSrc2;
uniform ivec2 uSrc1Size;
uniform ivec2 uSrc2Size;
uniform vec3 uTermWeight;      // mode 2: BLOOM_WEIGHTS

out vec4 fragColor;

// BORDER_REFLECT (OpenCV borderInterpolate): −1 → 0, n → n − 1, period 2n.
int reflectIndex(int p, int n) {
    if (n == 1) return 0;
    int m = p % (2 * n);
    if (m < 0) m += 2 * n;
    return m < n ? m : 2 * n - 1 - m;
}

// One axis of the overlap of texel j with [e0, e1).
float overlap(float e0, float e1, int j) {
    return max(0.0, min(e1, float(j + 1)) - max(e0, float(j)));
}

void main() {
    ivec2 o = ivec2(gl_FragCoord.xy);
    if (uMode == 0) {
        vec2 e0 = vec2(o) * uScale;
        vec2 e1 = min(e0 + uScale, vec2(uSrcSize));
        ivec2 lo = ivec2(floor(e0));
        ivec2 hi = min(ivec2(ceil(e1)) - 1, uSrcSize - 1);
        vec3 acc = vec3(0.0);
        float wsum = 0.0;
        for (int j = lo.y; j <= hi.y; ++j) {
            float wy = overlap(e0.y, e1.y, j);
            for (int i = lo.x; i <= hi.x; ++i) {
                float w = wy * overlap(e0.x, e1.x, i);
                vec3 c = texelFetch(uSrc, ivec2(i, j), 0).rgb;
                acc += w * (uExcess ? bloomExcess(c, uLumRow, uMaxExcess) : c);
                wsum += w;
            }
        }
        fragColor = vec4(acc / wsum, 1.0);
    } else if (uMode == 2) {
        fragColor = vec4(uTermWeight.x * texelFetch(uSrc, o, 0).rgb
                         + uTermWeight.y * upsampleLinear(uSrc1, uSrc1Size, uSrcSize, o)
                         + uTermWeight.z * upsampleLinear(uSrc2, uSrc2Size, uSrcSize, o), 1.0);
    } else {
        int n = uAxis.x == 1 ? uSrcSize.x : uSrcSize.y;
        int p = uAxis.x == 1 ? o.x : o.y;
        vec3 acc = vec3(0.0);
        for (int k = -uRadius; k <= uRadius; ++k) {
            int q = reflectIndex(p + k, n);
            ivec2 at = uAxis.x == 1 ? ivec2(q, o.y) : ivec2(o.x, q);
            int t = k + uRadius;
            acc += uWeights[t >> 2][t & 3] * texelFetch(uSrc, at, 0).rgb;
        }
        fragColor = vec4(acc, 1.0);
    }
}
