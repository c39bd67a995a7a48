#version 330 core
// A diffuse particle's streak: soft-edged, added to what lies behind it (additive blending).
in vec2 Corner;
in float Brightness;
out vec4 FragColor;
void main() {
    float r2 = dot(Corner, Corner);
    if (r2 > 1.0) discard;
    float w = (1.0 - r2) * (1.0 - r2);
    FragColor = vec4(vec3(Brightness * w), 1.0);
}
