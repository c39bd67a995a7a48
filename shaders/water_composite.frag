#version 330 core
// Water look, pass "composite": the water's surface over the background pass.
//   refraction: the background seen through the surface, shifted by the sideways drift of the
//     refracted ray (eta = 1/1.33) over the water's thickness, projected to the screen;
//   absorption: Beer-Lambert per channel, exp(-absorption * thickness);
//   reflection: the environment along the mirrored view ray, mixed in by Schlick's Fresnel with
//     F0 = 0.02 (water; ENVIRONMENT_LIGHT 0 leaves it out: the scene's environment_reflections);
//   specular: Blinn-Phong highlight of the scene's light (SHININESS, SPECULAR).
// Writes the window depth of what it shows (the water's smoothed surface, or the background's), so
// that later passes (spray, foam) are depth-tested against the water.
#ifndef ENVIRONMENT_LIGHT
#define ENVIRONMENT_LIGHT 1
#endif
#define ETA (1.0 / 1.33)
#define F0 0.02
#define SHININESS 200.0
#define SPECULAR 0.8

uniform sampler2D sceneColor;  // the background pass
uniform sampler2D sceneDepth;  // its window depth
uniform sampler2D eyeDepth;    // smoothed; 0 = no water
uniform sampler2D normals;     // view space
uniform sampler2D thickness;   // [m], half resolution, blurred
uniform mat4 projection;
uniform mat4 invView;
uniform vec2 viewport;         // [px]
uniform vec3 absorption;       // [1/m]
uniform vec3 lightPos;
uniform vec3 lightColor;
#if ENVIRONMENT_LIGHT
uniform samplerCube skybox;
#endif

out vec4 FragColor;

void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec2 uv = gl_FragCoord.xy / viewport;
    float d = texelFetch(eyeDepth, p, 0).r;
    if (d <= 0.0) {
        FragColor = vec4(texelFetch(sceneColor, p, 0).rgb, 1.0);
        gl_FragDepth = texelFetch(sceneDepth, p, 0).r;
        return;
    }
    vec2 focal = vec2(projection[0][0], projection[1][1]);
    vec3 position = vec3((uv * 2.0 - 1.0) / focal * d, -d);   // view space
    vec3 v = normalize(position);                              // eye -> surface
    vec3 n = normalize(texelFetch(normals, p, 0).xyz);
    float t = max(texture(thickness, uv).r, 0.0);

    vec3 drift = t * (refract(v, n, ETA) - v);
    vec2 shifted = clamp(uv + 0.5 * drift.xy * focal / d, vec2(0.0), vec2(1.0));
    vec3 transmitted = texture(sceneColor, shifted).rgb * exp(-absorption * t);

    float cosTheta = clamp(dot(n, -v), 0.0, 1.0);
    float fresnel = F0 + (1.0 - F0) * pow(1.0 - cosTheta, 5.0);
    vec3 nWorld = normalize(mat3(invView) * n), vWorld = normalize(mat3(invView) * v);
    vec3 surfaceWorld = (invView * vec4(position, 1.0)).xyz;
    vec3 toLight = normalize(lightPos - surfaceWorld);
    vec3 halfway = normalize(toLight - vWorld);
    float lit = dot(nWorld, toLight) > 0.0 ? pow(max(dot(nWorld, halfway), 0.0), SHININESS) : 0.0;
    vec3 specular = SPECULAR * lit * lightColor;
#if ENVIRONMENT_LIGHT
    vec3 reflected = texture(skybox, reflect(vWorld, nWorld)).rgb;
    vec3 colour = mix(transmitted, reflected, fresnel) + specular;
#else
    vec3 colour = (1.0 - fresnel) * transmitted + specular;
#endif
    FragColor = vec4(min(colour, vec3(1.0)), 1.0);
    vec4 clip = projection * vec4(position, 1.0);
    gl_FragDepth = 0.5 * (gl_DepthRange.diff * clip.z / clip.w + gl_DepthRange.near + gl_DepthRange.far);
}
