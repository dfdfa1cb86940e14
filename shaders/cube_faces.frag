// cube_faces.frag — level 0 of the environment cube from the band (cube_band.frag), fill "repeat".
//
// Mirrors inkproof/gloss/environment.py environment_from_frame + _fill_repeat (the paper's
// construction, Wucharz & Loviscach 2010; docs/model.md §6.1), variable for variable:
//   front   = band[:, m:m+n]                                      +Z
//   pos_x[:, :m] = band[:, n+m:]                                  +X: the left strip, mirrored
//   pos_x[:, m:] = band[:, -1:] · fade,  fade = (n−1−j)/max(n−m, 1), j = m..n−1   (→ 0 at −Z)
//   neg_x[:, n−m:] = band[:, :m]                                  −X: the right strip
//   neg_x[:, :n−m] = band[:, :1] · fade[::-1]  (= col/max(n−m, 1))
//   top    (+Y) = front[:1]  repeated on every row; bottom (−Y) = front[-1:] repeated
//   back   (−Z) = 0
// Output: the n × 6n strip (common.glsl), face f in rows f·n .. f·n + n − 1.
//
//     +X face:  | strip, mirrored (m) | outermost column × (n-1-j)/(n-m), j = m..n-1 |
//               s = 0 (touches +Z)                                   s = 1 (touches -Z)

uniform sampler2D uBand;   // n × (n + 2m) linear RGB (cube_band.frag)
uniform int uN;
uniform int uM;

out vec4 fragColor;

vec3 band(int col, int row) { return texelFetch(uBand, ivec2(col, row), 0).rgb; }

void main() {
    int col = int(gl_FragCoord.x);
    int y = int(gl_FragCoord.y);
    int face = y / uN;
    int row = y - face * uN;
    int n = uN;
    int m = uM;
    float fadeDen = float(max(n - m, 1));
    vec3 rgb;
    if (face == 0) {        // +X
        rgb = col < m ? band(n + m + col, row) : band(n + 2 * m - 1, row) * (float(n - 1 - col) / fadeDen);
    } else if (face == 1) { // −X
        rgb = col >= n - m ? band(col - (n - m), row) : band(0, row) * (float(col) / fadeDen);
    } else if (face == 2) { // +Y: the front face's row 0, repeated
        rgb = band(m + col, 0);
    } else if (face == 3) { // −Y: the front face's row n−1, repeated
        rgb = band(m + col, n - 1);
    } else if (face == 4) { // +Z: the crop, mirrored
        rgb = band(m + col, row);
    } else {                // −Z: behind the screen
        rgb = vec3(0.0);
    }
    fragColor = vec4(rgb, 1.0);
}
