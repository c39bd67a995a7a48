#version 330 core
// Water look, the glass tank (water_look.tank): a face of the open-topped box as a thin glass pane,
// seen from either side (the far walls from inside, the near ones from outside).
//   reflection: the environment along the mirrored view ray, weighted by a thin pane's reflectance
//     (two surfaces and the light bouncing between them): R = 2F / (1 + F), F = Schlick's with F0;
//   transmission: the rest, less what the glass absorbs along its slanted path,
//     TRANSMITTANCE^(1 / cos theta): the panes darken towards grazing views, so the tank's outline
//     reads. A thin pane leaves a ray parallel to itself (shifted by its thickness, not modelled);
//   rim: on the walls below rimTop (world y), a band of RIM_COLOR over the glass, RIM_OPACITY opaque.
// Output is premultiplied (blend ONE, ONE_MINUS_SRC_ALPHA): rgb = the light the pane adds, a = the
// share of what lies behind it that it takes away.
// F0, TRANSMITTANCE, RIM_COLOR and RIM_OPACITY: #defined by render.py (its TANK_GLASS_* constants).
#define MIN_COS 1e-3  // keeps 1 / cos theta finite edge-on

in vec3 WorldPos;
in vec3 Normal;
uniform vec3 viewPos;
uniform float rimTop;
uniform samplerCube skybox;
out vec4 FragColor;

void main() {
    vec3 v = normalize(WorldPos - viewPos);   // eye -> pane
    vec3 n = normalize(Normal);
    if (dot(n, v) > 0.0) n = -n;              // a far wall: its inner side faces the eye
    float cosTheta = clamp(-dot(n, v), MIN_COS, 1.0);
    float f = F0 + (1.0 - F0) * pow(1.0 - cosTheta, 5.0);
    float reflectance = 2.0 * f / (1.0 + f);
    float transmitted = (1.0 - reflectance) * pow(TRANSMITTANCE, 1.0 / cosTheta);
    vec4 pane = vec4(reflectance * texture(skybox, reflect(v, n)).rgb, 1.0 - transmitted);
    if (abs(n.y) < 0.5 && WorldPos.y < rimTop) {  // walls only: the floor is all below the rim
        pane = mix(pane, vec4(RIM_COLOR, 1.0), RIM_OPACITY);
    }
    FragColor = pane;
}
