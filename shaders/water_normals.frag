#version 330 core
// Water look, pass "normals": view-space normals of the smoothed depth. At each pixel the
// surface's tangents are the smaller of the two one-sided differences of the view-space position
// along x and along y (the larger one straddles an edge where the depth jumps); a side without
// water is not used. Pixels without water get (0, 0, 0, 0); with water, (n, 1), n facing the eye.
uniform sampler2D depth;
uniform vec2 viewport;   // [px]
uniform vec2 focal;      // projection[0][0], projection[1][1]

out vec4 Normal;

vec3 viewPosition(ivec2 p, float d) {
    vec2 ndc = (vec2(p) + 0.5) / viewport * 2.0 - 1.0;
    return vec3(ndc / focal * d, -d);
}

// The smaller one-sided difference along `step` at p (position c), or the only one there is.
vec3 tangent(ivec2 p, vec3 c, ivec2 step) {
    ivec2 last = textureSize(depth, 0) - 1;
    ivec2 pa = p + step, pb = p - step;
    float da = all(lessThanEqual(pa, last)) ? texelFetch(depth, pa, 0).r : 0.0;
    float db = all(greaterThanEqual(pb, ivec2(0))) ? texelFetch(depth, pb, 0).r : 0.0;
    vec3 forward = viewPosition(pa, da) - c, backward = c - viewPosition(pb, db);
    if (da <= 0.0) return db > 0.0 ? backward : vec3(step, 0.0);
    if (db <= 0.0) return forward;
    return abs(forward.z) < abs(backward.z) ? forward : backward;
}

void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    float d = texelFetch(depth, p, 0).r;
    if (d <= 0.0) {
        Normal = vec4(0.0);
        return;
    }
    vec3 c = viewPosition(p, d);
    vec3 n = normalize(cross(tangent(p, c, ivec2(1, 0)), tangent(p, c, ivec2(0, 1))));
    if (dot(n, c) > 0.0) n = -n;   // towards the eye
    Normal = vec4(n, 1.0);
}
