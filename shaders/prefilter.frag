// prefilter.frag — one GGX-prefiltered level of the split sum (Karis 2013), docs/model.md §8
// "Prefiltered environment":
//
//   LD(R) = Σ_l L_l · w_l / Σ_l w_l,   c = R·l,
//           x = (1 + c)/2 · (α² − 1) + 1   (= NoH²(α² − 1) + 1 with n = v = R, NoH² = (1 + c)/2),
//   the GGX weight c · Ω_l / x² split exactly into a core c · Ω_l · max(1/x² − 1/x_e², 0) over the
//   source texels l with c > cos_support (x < x_e, D ≥ ε·D_peak) and a tail
//   c · Ω_l · min(1/x², 1/x_e²) over every texel of a coarse level (16² faces) with c > 0.
//
// Mirrors inkproof/gloss/dfg.py prefilter_level_numpy (the dense reference: same weights, same
// mask, normalised) evaluated only over the window of each source face the support cone can
// reach, as inkproof/gloss/kernel.py _prefilter_kernel does (same sum: the texels outside the
// window have weight 0). D's constant α²/π cancels in the normalisation. One output texel per
// fragment; the output is one level of the prefiltered atlas at rows uOutY.., each face with its
// one-texel clamp-to-edge border (common.glsl, cubeBilinearPadded): a border texel is the filtered
// value of the edge texel it repeats. The renderer draws only the rectangles of each face that
// the page's reflections can read (scissor), docs/viewer.md "Renderer".
//
// Window (kernel._prefilter_kernel docstring): on face g, with a = R·SC[g], b = R·MAJOR[g],
// σ = sin θs, the face coordinate u = l·SC / l·MA of the support cone's rim solves
// (b² − σ²) u² − 2ab u + (a² − σ²) = 0; for b > σ the cone covers u between the roots, otherwise
// the whole face; b < cos(θs + acos(1/√3)) (uCosSkip) means the cone cannot reach face g.

uniform sampler2D uSource;    // box-mip level, m × 6m strip (cube_mip.frag)
uniform sampler2D uGeometry;  // m × 6m: xyz = unit texel-centre direction, w = texel solid angle (sr)
uniform int uSourceSize;      // m
uniform int uOutSize;         // n = PrefilterLevel.face_size
uniform int uOutY;            // first row of this level in the atlas
uniform float uA2m1;          // α² − 1, α = PrefilterLevel.alpha
uniform float uCosS;          // PrefilterLevel.cos_support
uniform float uSinS;          // √(1 − cos_support²)
uniform float uCosSkip;       // cos(acos(cos_support) + acos(1/√3)), or −2 when every face is reached
uniform float uTailW;         // PrefilterLevel.tail_weight = 1/x_e² (0: no tail)
uniform sampler2D uTail;      // box-mip level PrefilterLevel.tail_level, q × 6q (only read when uTailW > 0)
uniform sampler2D uTailGeometry;  // its q × 6q directions and solid angles
uniform int uTailSize;        // q

out vec4 fragColor;

// Slack on the window's face coordinates: float32 roots can move an edge texel's boundary by ~1e-6;
// a texel that is in the window by mistake still gets weight 0 from the mask, one left out by
// mistake would change the sum.
const float WINDOW_SLACK = 1e-4;

void main() {
    int y = int(gl_FragCoord.y) - uOutY;
    int f = y / (uOutSize + 2);
    int row = clamp(y - f * (uOutSize + 2) - 1, 0, uOutSize - 1);
    int col = clamp(int(gl_FragCoord.x) - 1, 0, uOutSize - 1);
    vec3 R = cubeTexelDirection(f, row, col, uOutSize);
    int m = uSourceSize;
    float fm = float(m);
    float s2 = uSinS * uSinS;
    vec3 acc = vec3(0.0);
    float wsum = 0.0;
    for (int g = 0; g < 6; ++g) {
        float b = dot(R, CUBE_MAJOR[g]);
        if (b < uCosSkip) continue;
        float u0 = -1.0;
        float u1 = 1.0;
        float v0 = -1.0;
        float v1 = 1.0;
        if (b > uSinS) {
            float den = b * b - s2;
            float a = dot(R, CUBE_SC[g]);
            float root = uSinS * sqrt(a * a + den);
            u0 = (a * b - root) / den;
            u1 = (a * b + root) / den;
            a = dot(R, CUBE_TC[g]);
            root = uSinS * sqrt(a * a + den);
            v0 = (a * b - root) / den;
            v1 = (a * b + root) / den;
        }
        if (u0 > 1.0 || u1 < -1.0 || v0 > 1.0 || v1 < -1.0) continue;
        int c0 = max(0, int(floor((max(u0 - WINDOW_SLACK, -1.0) + 1.0) * 0.5 * fm)));
        int c1 = min(m - 1, int(floor((min(u1 + WINDOW_SLACK, 1.0) + 1.0) * 0.5 * fm)));
        int r0 = max(0, int(floor((max(v0 - WINDOW_SLACK, -1.0) + 1.0) * 0.5 * fm)));
        int r1 = min(m - 1, int(floor((min(v1 + WINDOW_SLACK, 1.0) + 1.0) * 0.5 * fm)));
        int base = g * m;
        for (int rr = r0; rr <= r1; ++rr) {
            for (int cc = c0; cc <= c1; ++cc) {
                ivec2 p = ivec2(cc, base + rr);
                vec4 geo = texelFetch(uGeometry, p, 0);
                float c = dot(R, geo.xyz);
                if (c > uCosS && c > 0.0) {
                    float x = (1.0 + c) * 0.5 * uA2m1 + 1.0;
                    float w = c * geo.w * max(1.0 / (x * x) - uTailW, 0.0);
                    acc += w * texelFetch(uSource, p, 0).rgb;
                    wsum += w;
                }
            }
        }
    }
    if (uTailW > 0.0) {
        // the tail min(1/x², 1/x_e²) over every texel of the coarse level facing R (c > 0)
        for (int rr = 0; rr < 6 * uTailSize; ++rr) {
            for (int cc = 0; cc < uTailSize; ++cc) {
                ivec2 p = ivec2(cc, rr);
                vec4 geo = texelFetch(uTailGeometry, p, 0);
                float c = dot(R, geo.xyz);
                if (c > 0.0) {
                    float x = (1.0 + c) * 0.5 * uA2m1 + 1.0;
                    float w = c * geo.w * min(1.0 / (x * x), uTailW);
                    acc += w * texelFetch(uTail, p, 0).rgb;
                    wsum += w;
                }
            }
        }
    }
    fragColor = vec4(acc / wsum, 1.0);
}
