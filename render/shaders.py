"""GLSL 3.30 core sources of the rasterizer (:mod:`render.raster`).

Programs
--------
``cheap``
    View-space depth in metres (location 1) and the part's label (location 2), no
    lighting: the whole geometry pass without ``"rgb"``, and the depth pre-pass with it.
``lit``
    Linear radiance (location 0), drawn after the pre-pass with ``GL_EQUAL`` so every
    pixel is shaded once. Variants per :class:`LitFeatures` (:func:`lit_fragment`).
``shadow``
    Depth-only pass from the sun into the shadow map.
``sky``
    A full-screen triangle at the far plane drawn after the geometry with ``GL_LEQUAL``,
    so it only runs where nothing was drawn; writes sky radiance to location 0.

Positions reach the GPU as float32 world coordinates. The vertex shaders subtract the
camera position given as a float32 pair (``u_cam_hi + u_cam_lo`` = the float64 position),
so camera-relative positions keep float32 precision of the *local* distances even 200 m
from the world origin; all lighting is computed in that camera-relative world frame
(``rel``). Procedural textures use absolute world positions, so both stereo views see the
same surface detail.
"""

from __future__ import annotations

from dataclasses import dataclass

#: Texture codes (``TEXTURE`` define) for :attr:`render.geometry.Material.texture`.
TEXTURE_CODES: dict[str, int] = {"": 0, "grain": 1, "soil": 2, "crop": 3}

#: Most spot lights a frame can have (the ``N_SPOTS`` of a lit shader variant).
MAX_SPOT_LIGHTS = 8

_HEADER = "#version 330 core\n"

_SCENE_VERTEX_BODY = """
layout(location = 0) in vec3 a_position;   // world, m (float32)
layout(location = 1) in vec3 a_normal;     // world, unit

uniform vec3 u_cam_hi;          // camera position, world, m: float32 high part
uniform vec3 u_cam_lo;          // and the float32 remainder
uniform mat3 u_cam_from_world;  // rotation world -> OpenCV camera
uniform mat4 u_clip_from_cam;   // OpenCV camera (x right, y down, z forward) -> clip

out vec3 v_rel;      // world-frame position relative to the camera, m
out vec3 v_world;    // world position, m (for world-anchored textures)
out vec3 v_normal;   // world-frame vertex normal
out float v_z_cam;   // depth along the optical axis, m

invariant gl_Position;  // the depth pre-pass and the lit pass must agree bit for bit

void main() {
    vec3 rel = (a_position - u_cam_hi) - u_cam_lo;
    vec3 cam = u_cam_from_world * rel;
    v_rel = rel;
    v_world = a_position;
    v_normal = a_normal;
    v_z_cam = cam.z;
    gl_Position = u_clip_from_cam * vec4(cam, 1.0);
}
"""

SCENE_VERTEX = _HEADER + _SCENE_VERTEX_BODY

CHEAP_FRAGMENT = (
    _HEADER
    + """
in vec3 v_rel;
in vec3 v_world;
in vec3 v_normal;
in float v_z_cam;

uniform uint u_label;

layout(location = 1) out float o_depth;
layout(location = 2) out uint o_label;

void main() {
    o_depth = v_z_cam;
    o_label = u_label;
}
"""
)

_NOISE = """
// lowbias32 integer finaliser (C. Wellons, "Hash function prospector"): a deterministic
// hash with good avalanche on every GPU/CPU, ~8 integer operations.
uint lowbias32(uint h) {
    h ^= h >> 16u;
    h *= 0x7feb352du;
    h ^= h >> 15u;
    h *= 0x846ca68bu;
    h ^= h >> 16u;
    return h;
}

float lattice(uint h) {
    return float(lowbias32(h) >> 8u) * (2.0 / 16777215.0) - 1.0;  // [-1, 1]
}

// 2D value noise in [-1, 1], one lattice cell per unit of p; seed decorrelates octaves.
float value_noise(vec2 p, uint seed) {
    vec2 f = floor(p);
    vec2 t = p - f;
    t = t * t * (3.0 - 2.0 * t);
    uint hx0 = uint(int(f.x)) * 0x8da6b343u;
    uint hy0 = uint(int(f.y)) * 0xd8163841u + seed;
    uint hx1 = hx0 + 0x8da6b343u;
    uint hy1 = hy0 + 0xd8163841u;
    float a = lattice(hx0 ^ hy0);
    float b = lattice(hx1 ^ hy0);
    float c = lattice(hx0 ^ hy1);
    float d = lattice(hx1 ^ hy1);
    return mix(mix(a, b, t.x), mix(c, d, t.x), t.y);
}

// Octaves of value noise, band-limited by the pixel footprint: an octave whose cells are
// smaller than about a pixel fades to its mean (0), so sub-pixel detail never aliases into
// view-dependent speckle (both stereo views then see the same pattern). p_cells: position
// in units of the coarsest cell; footprint_cells: one pixel in the same units.
// Returns roughly [-1, 1].
float fbm(vec2 p_cells, float footprint_cells, int octaves, float gain) {
    float norm = 0.0;
    float amplitude = 1.0;
    for (int i = 0; i < octaves; ++i) {
        norm += amplitude;
        amplitude *= gain;
    }
    float sum = 0.0;
    amplitude = 1.0;
    float frequency = 1.0;
    for (int i = 0; i < octaves; ++i) {
        float keep = smoothstep(0.7, 1.6, 1.0 / max(footprint_cells * frequency, 1e-9));
        if (keep <= 0.0) break;  // finer octaves are smaller still
        sum += keep * amplitude * value_noise(p_cells * frequency, uint(i) * 0x9e3779b9u);
        amplitude *= gain;
        frequency *= 2.0;
    }
    return sum / norm;
}

// World position projected on the plane most nearly facing the geometric normal ng, in
// units of cell_m (z in units of cell_m * z_stretch): a world-anchored 2D texture
// coordinate that is the same for every view of the surface.
vec2 plane_coords(vec3 world, vec3 ng, float cell_m, float z_stretch) {
    vec3 q = world / vec3(cell_m, cell_m, cell_m * z_stretch);
    vec3 a = abs(ng);
    if (a.z >= a.x && a.z >= a.y) return q.xy;
    return a.x >= a.y ? q.yz : q.xz;
}
"""


@dataclass(frozen=True)
class LitFeatures:
    """What one variant of the lit fragment shader computes (compile-time switches).

    llvmpipe evaluates both sides of every branch, even on a uniform, so each feature is
    compiled in or out (``#if``) rather than switched at run time. ``texture``: a
    :data:`TEXTURE_CODES` value; ``specular``: Blinn-Phong highlight; ``sun``: direct
    sun; ``shadows``: shadow-map lookup (needs ``sun``); ``spots``: number of spot
    lights (0..:data:`MAX_SPOT_LIGHTS`); ``fog``: exponential distance fog.
    """

    texture: int = 0
    specular: bool = False
    sun: bool = False
    shadows: bool = False
    spots: int = 0
    fog: bool = False

    def __post_init__(self) -> None:
        if self.texture not in TEXTURE_CODES.values():
            raise ValueError(f"texture code must be one of {sorted(TEXTURE_CODES.values())}")
        if not 0 <= self.spots <= MAX_SPOT_LIGHTS:
            raise ValueError(f"spots must be in [0, {MAX_SPOT_LIGHTS}], got {self.spots}")

    def defines(self) -> str:
        """The ``#define`` lines that select this variant."""
        return (
            f"#define TEXTURE {self.texture}\n"
            f"#define SPECULAR {int(self.specular)}\n"
            f"#define SUN {int(self.sun)}\n"
            f"#define SHADOWS {int(self.sun and self.shadows)}\n"
            f"#define N_SPOTS {self.spots}\n"
            f"#define FOG {int(self.fog)}\n"
        )


_LIT_BODY = """
in vec3 v_rel;
in vec3 v_world;
in vec3 v_normal;
in float v_z_cam;

// Material
uniform vec3 u_albedo;
uniform float u_specular;
uniform float u_shininess;
uniform float u_texture_scale_m;

// Sun
uniform vec3 u_sun_dir;           // unit, toward the sun
uniform vec3 u_sun_rgb;
uniform sampler2DShadow u_shadow_map;
uniform mat4 u_shadow_from_rel;   // rel (world, camera-relative) -> [0, 1]^3 shadow coords
uniform float u_shadow_texel_m;   // world size of one shadow-map texel
uniform float u_shadow_depth_m;   // world depth range of the shadow map

// Sky ambient (hemispheric: up = sky, down = ground bounce)
uniform vec3 u_ambient_up;
uniform vec3 u_ambient_down;

#if N_SPOTS > 0
// Spot lights (camera-relative positions)
uniform vec3 u_spot_pos[N_SPOTS];
uniform vec3 u_spot_dir[N_SPOTS];
uniform vec3 u_spot_rgb[N_SPOTS];     // radiance at 1 m on the axis
uniform vec2 u_spot_cos[N_SPOTS];     // (cos outer half-angle, cos inner half-angle)
#endif

// Fog
uniform float u_fog_density;      // 1/m
uniform vec3 u_fog_rgb;           // in-scattered radiance at infinite distance
uniform vec3 u_fog_sun_rgb;       // extra in-scatter toward the sun
uniform float u_fog_sun_exponent;

// The part's label (for the one-pass render of colour, depth and labels)
uniform uint u_label;

layout(location = 0) out vec4 o_rgb;
layout(location = 1) out float o_depth;
layout(location = 2) out uint o_label;

#if SHADOWS
float shadow_visibility(vec3 rel, float n_dot_l) {
    vec4 s = u_shadow_from_rel * vec4(rel, 1.0);
    // Slope-scaled receiver bias: one texel plus 1.5 tan(theta) texels (capped).
    float tan_theta = sqrt(max(1.0 - n_dot_l * n_dot_l, 0.0)) / max(n_dot_l, 0.05);
    float bias_m = u_shadow_texel_m * (1.0 + 1.5 * min(tan_theta, 10.0));
    // Hardware PCF: bilinear interpolation of the 2x2 nearest depth comparisons.
    return texture(u_shadow_map, vec3(s.xy, s.z - bias_m / u_shadow_depth_m));
}
#endif

// Albedo factor of the procedural texture (mean ~1) at this fragment.
float texture_factor(vec3 ng, float footprint_m) {
    float s = u_texture_scale_m;
#if TEXTURE == 1
    // Grain: kernels at the feature size on top of clumps 2-8x larger, with strong
    // contrast (stereo matching needs it).
    float c = 8.0 * s;
    float n = fbm(plane_coords(v_world, ng, c, 1.0), footprint_m / c, 4, 1.2);
    return clamp(1.0 + 1.2 * n, 0.15, 2.0);
#elif TEXTURE == 2
    // Soil: clods and crumbs.
    float c = 8.0 * s;
    float n = fbm(plane_coords(v_world, ng, c, 1.0), footprint_m / c, 4, 0.7);
    return clamp(1.0 + 0.8 * n, 0.3, 1.8);
#elif TEXTURE == 3
    // Crop and stubble: stalks, stretched 6x along z on vertical faces.
    float c = 4.0 * s;
    float n = fbm(plane_coords(v_world, ng, c, 6.0), footprint_m / c, 3, 0.8);
    return clamp(1.0 + 0.9 * n, 0.25, 1.9);
#else
    return 1.0;
#endif
}

void main() {
    vec3 to_cam = -v_rel;
    float dist = length(to_cam);
    vec3 view = to_cam / max(dist, 1e-9);

    // Geometric face normal from screen derivatives, turned toward the camera; the
    // interpolated normal is then put into the same hemisphere (two-sided shading that
    // does not depend on the winding).
    vec3 dx = dFdx(v_rel);
    vec3 dy = dFdy(v_rel);
    vec3 ng = cross(dx, dy);
    float ng_len = length(ng);
    ng = ng_len > 0.0 ? ng / ng_len : view;
    ng = dot(ng, view) < 0.0 ? -ng : ng;
    float n_len = length(v_normal);
    vec3 n = n_len > 1e-6 ? v_normal / n_len : ng;
    n = dot(n, ng) < 0.0 ? -n : n;

#if TEXTURE > 0
    vec3 albedo = u_albedo * texture_factor(ng, max(length(dx), length(dy)));
#else
    vec3 albedo = u_albedo;
#endif

    vec3 diffuse = mix(u_ambient_down, u_ambient_up, 0.5 + 0.5 * n.z);
    vec3 specular = vec3(0.0);

#if SUN
    // Lit side only (a smooth normal may face the sun on a face that does not).
    float n_dot_l = dot(n, u_sun_dir) > 0.0 && dot(ng, u_sun_dir) > -0.05
        ? dot(n, u_sun_dir) : 0.0;
#if SHADOWS
    vec3 e_sun = u_sun_rgb * shadow_visibility(v_rel, max(n_dot_l, 1e-3));
#else
    vec3 e_sun = u_sun_rgb;
#endif
    diffuse += e_sun * n_dot_l;
#if SPECULAR
    vec3 h_sun = normalize(u_sun_dir + view);
    specular += e_sun * (u_specular * pow(max(dot(n, h_sun), 0.0), u_shininess) * n_dot_l);
#endif
#endif

#if N_SPOTS > 0
    for (int i = 0; i < N_SPOTS; ++i) {
        vec3 to_light = u_spot_pos[i] - v_rel;
        float d2 = max(dot(to_light, to_light), 1e-4);
        vec3 l = to_light * inversesqrt(d2);
        float n_dot_s = max(dot(n, l), 0.0);
        float cone = smoothstep(u_spot_cos[i].x, u_spot_cos[i].y, dot(-l, u_spot_dir[i]));
        vec3 e = u_spot_rgb[i] * (cone / d2);
        diffuse += e * n_dot_s;
#if SPECULAR
        vec3 h = normalize(l + view);
        specular += e * (u_specular * pow(max(dot(n, h), 0.0), u_shininess) * n_dot_s);
#endif
    }
#endif

    vec3 rgb = albedo * diffuse + specular;
#if FOG
    float transmit = exp(-u_fog_density * dist);
    vec3 fog = u_fog_rgb
        + u_fog_sun_rgb * pow(max(dot(-view, u_sun_dir), 0.0), u_fog_sun_exponent);
    rgb = rgb * transmit + fog * (1.0 - transmit);
#endif
    o_rgb = vec4(rgb, 1.0);
    o_depth = v_z_cam;
    o_label = u_label;
}
"""


def lit_fragment(features: LitFeatures) -> str:
    """GLSL source of the lit fragment shader variant ``features`` (writes the radiance at
    location 0, and the depth and label at 1 and 2 for the renders that route them)."""
    return _HEADER + features.defines() + _NOISE + _LIT_BODY


SHADOW_VERTEX = (
    _HEADER
    + """
layout(location = 0) in vec3 a_position;
uniform vec3 u_cam_hi;
uniform vec3 u_cam_lo;
uniform mat4 u_clip_from_rel;   // camera-relative world -> light clip (orthographic)
void main() {
    vec3 rel = (a_position - u_cam_hi) - u_cam_lo;
    gl_Position = u_clip_from_rel * vec4(rel, 1.0);
}
"""
)

SHADOW_FRAGMENT = _HEADER + "void main() {}\n"

SKY_VERTEX = (
    _HEADER
    + """
// A triangle covering the screen, at the far plane (NDC z = 1).
void main() {
    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    gl_Position = vec4(p * 2.0 - 1.0, 1.0, 1.0);
}
"""
)

SKY_FRAGMENT = (
    _HEADER
    + """
uniform mat3 u_world_from_pixel;  // R_world_cam * K^-1: (u, v, 1) -> world ray direction
uniform vec3 u_zenith_rgb;
uniform vec3 u_horizon_rgb;
uniform vec3 u_ground_rgb;        // below the horizon (no geometry there)
uniform vec3 u_sun_dir;
uniform float u_sun_disc_cos;     // cos of the disc's angular radius
uniform vec3 u_sun_disc_rgb;      // 0 = no disc
uniform vec3 u_sun_glow_rgb;
uniform float u_sun_glow_exponent;

layout(location = 0) out vec4 o_rgb;

void main() {
    // Window coordinates have pixel centres at +0.5; image pixel centres are integers.
    vec2 uv = gl_FragCoord.xy - 0.5;
    vec3 d = normalize(u_world_from_pixel * vec3(uv, 1.0));
    float up = d.z;
    vec3 rgb = up >= 0.0
        ? mix(u_horizon_rgb, u_zenith_rgb, sqrt(up))
        : mix(u_horizon_rgb, u_ground_rgb, sqrt(min(-up * 8.0, 1.0)));
    float c = dot(d, u_sun_dir);
    rgb += u_sun_glow_rgb * pow(max(c, 0.0), u_sun_glow_exponent);
    // Disc with a one-sample-wide smooth edge (in cos units) to avoid a jagged rim.
    float edge = smoothstep(u_sun_disc_cos - 2e-6, u_sun_disc_cos + 2e-6, c);
    rgb += u_sun_disc_rgb * edge;
    o_rgb = vec4(rgb, 1.0);
}
"""
)
