// Scene pass: the seabed and the tags seen by the camera, lit by the sun and the lamp, seen
// through the water (Akkaynak & Treibitz 2018). Writes linear radiance (already times the
// exposure) and the landmark id (0, or landmark + 1 on a tag's black square), `supersample`
// texels per output pixel.
//
// Vertices are projected with the camera's radtan distortion (the model of nekton-geom's
// `PinholeRadtan::project`) straight into the output image; edges are straight between
// distorted vertices, so meshes are kept fine (seabed edges <= 0.25 m, `refine.rs`; tags split
// into their cells, `pipeline.rs`).

struct Frame {
    clip_from_rel: mat4x4<f32>,  // clip coordinates from (world point - camera centre)
    camera_pos: vec4<f32>,       // camera centre in W
    axis: vec4<f32>,             // optical axis in W; w: lamp intensity I0
    beta_d: vec4<f32>,           // rgb: attenuation 1/m; w: lamp beam exponent
    beta_b: vec4<f32>,           // rgb: backscatter 1/m; w: exposure
    veil: vec4<f32>,             // rgb: veiling light at this camera depth; w: sun at the surface
    albedo: vec4<f32>,           // xy: world xy of the albedo texture's corner; zw: 1 / its extent, 1/m
    extra: vec4<f32>,            // x: how far tags are pulled towards the camera in depth, m
    camera_x: vec4<f32>,         // xyz: rows of the rotation camera from world
    camera_y: vec4<f32>,
    camera_z: vec4<f32>,
    intrinsics: vec4<f32>,       // fx, fy, cx, cy of the target, texels
    distortion: vec4<f32>,       // k1, k2, p1, p2
    view: vec4<f32>,             // xy: target size, texels; z: largest r^2 of the radial term; w: near plane, m
    waves: array<vec4<f32>, 4>,  // caustics' surface waves: kx, ky (rad/m), amplitude (m), phase now
    sun: vec4<f32>,              // xy: shift back to the surface per metre of depth; z: ray length per metre of depth; w: 1 - 1/n
    caustic: vec4<f32>,          // x: focus floor; y: its growth per metre of ray (the sun's disc); z: diffuse share's attenuation, 1/m
};

// Whether the sunlight forms caustics (fixed per pipeline: lavapipe runs every side of a
// branch, so without caustics their code is compiled out).
override CAUSTICS: bool = false;

// Sunlight focused by the surface waves at a point of the seabed or a tag, relative to a flat
// surface (see `effects.rs`): 1 / |det J| of the surface-to-seabed map along the refracted
// sun ray, the focus softened by the sun's disc, and the diffuse share of the light unfocused.
fn caustic(world: vec3<f32>) -> f32 {
    let depth = max(-world.z, 0.0);
    let s = world.xy - frame.sun.xy * depth;
    let path = depth * frame.sun.z;
    var hxx = 0.0;
    var hxy = 0.0;
    var hyy = 0.0;
    for (var i = 0; i < 4; i = i + 1) {
        let w = frame.waves[i];
        let a = w.z * sin(dot(w.xy, s) + w.w);
        hxx = hxx - a * w.x * w.x;
        hxy = hxy - a * w.x * w.y;
        hyy = hyy - a * w.y * w.y;
    }
    let l = path * frame.sun.w;
    let det = (1.0 + l * hxx) * (1.0 + l * hyy) - l * l * hxy * hxy;
    let focused = 1.0 / max(abs(det), frame.caustic.x + frame.caustic.y * path);
    let diffuse = 1.0 - exp(-frame.caustic.z * depth);
    return mix(focused, 1.0, diffuse);
}

// Clip coordinates of (world point - camera centre) `rel`: depth and w of the undistorted
// pinhole (`clip_from_rel`), x and y through the distortion. Points nearer than the near plane
// are projected as if on it (they are clipped), and the radial term stops growing at
// `view.z` (beyond the image, where a fitted polynomial may fold back).
fn project(rel: vec3<f32>) -> vec4<f32> {
    let pinhole = frame.clip_from_rel * vec4<f32>(rel, 1.0);
    let p = vec3<f32>(dot(frame.camera_x.xyz, rel), dot(frame.camera_y.xyz, rel), dot(frame.camera_z.xyz, rel));
    let xn = p.xy / max(p.z, frame.view.w);
    let rr = dot(xn, xn);
    let r2 = min(rr, frame.view.z);
    let k = frame.distortion;
    let radial = 1.0 + r2 * (k.x + k.y * r2);
    let xy = xn.x * xn.y;
    let xd = xn * radial + vec2<f32>(
        2.0 * k.z * xy + k.w * (rr + 2.0 * xn.x * xn.x),
        k.z * (rr + 2.0 * xn.y * xn.y) + 2.0 * k.w * xy,
    );
    let pixel = frame.intrinsics.xy * xd + frame.intrinsics.zw;
    let ndc = vec2<f32>(2.0 * pixel.x / frame.view.x - 1.0, 1.0 - 2.0 * pixel.y / frame.view.y);
    return vec4<f32>(ndc * pinhole.w, pinhole.z, pinhole.w);
}

@group(0) @binding(0) var<uniform> frame: Frame;
// The seabed albedo, baked once per scene (`albedo.wgsl`), mipmapped, sampled trilinearly.
@group(0) @binding(1) var albedo_map: texture_2d<f32>;
@group(0) @binding(2) var albedo_sampler: sampler;

struct VertexIn {
    @location(0) pos: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) material: u32,
    @location(4) bits: vec2<u32>,
    @location(5) cover: vec4<u32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) @interpolate(flat) material: u32,
    @location(4) @interpolate(flat) bits: vec2<u32>,
    @location(5) @interpolate(flat) cover: vec4<u32>,
};

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    var out: VertexOut;
    let rel = v.pos - frame.camera_pos.xyz;
    let clip = project(rel);
    out.clip = clip;
    if (v.material != 0u) {
        // Pull the tag towards the camera in depth only (x, y and w unchanged, so the
        // projection and the perspective-correct cell coordinates stay exact): the seabed mesh
        // may not poke through a tag resting on it.
        let d = length(rel);
        let pulled = frame.clip_from_rel * vec4<f32>(rel * max(1.0 - frame.extra.x / d, 0.5), 1.0);
        out.clip = vec4<f32>(clip.xy, pulled.z / pulled.w * clip.w, clip.w);
    }
    out.world = v.pos;
    out.normal = v.normal;
    out.uv = v.uv;
    out.material = v.material;
    out.bits = v.bits;
    out.cover = v.cover;
    return out;
}

// ---- tags --------------------------------------------------------------------------------

// Albedo of cell `cell` (-1..8 each) of a tag with row-major data bits `bits`.
fn tag_albedo(cell: vec2<i32>, bits: vec2<u32>) -> f32 {
    let white = 0.85;
    let black = 0.04;
    if (cell.x < 0 || cell.y < 0 || cell.x > 7 || cell.y > 7) {
        return white;
    }
    if (cell.x == 0 || cell.y == 0 || cell.x == 7 || cell.y == 7) {
        return black;
    }
    let k = u32((cell.y - 1) * 6 + (cell.x - 1));
    var word = bits.x;
    var shift = k;
    if (k >= 32u) {
        word = bits.y;
        shift = k - 32u;
    }
    return select(black, white, ((word >> shift) & 1u) == 1u);
}

struct FragmentOut {
    @location(0) radiance: vec4<f32>,
    @location(1) id: u32,
};

// Lighting and water along the ray from the camera to a point of albedo `albedo` with normal
// `normal` at `world`, the sunlight times `sun_gain` (the caustics).
fn shade(world: vec3<f32>, normal: vec3<f32>, albedo: vec3<f32>, sun_gain: f32) -> vec4<f32> {
    let n = normalize(normal);
    let rel = world - frame.camera_pos.xyz;
    let d = max(length(rel), 1e-3);
    let ray = rel / d;
    let beta_d = frame.beta_d.xyz;
    // Lamp at the camera: I0 cos^n(theta) e^(-beta d) / d^2 down, Lambert at the seabed.
    let cos_axis = max(dot(ray, frame.axis.xyz), 0.0);
    let cos_in = abs(dot(n, ray));
    let lamp = frame.axis.w * pow(cos_axis, frame.beta_d.w) * exp(-beta_d * d) / (d * d) * cos_in;
    // Sunlight from above, attenuated with the depth of the point.
    let sun = frame.veil.w * exp(-beta_d * max(-world.z, 0.0)) * max(abs(n.z), 0.0);
    let j = albedo / 3.14159265 * (lamp + sun * sun_gain) * frame.beta_b.w;
    let radiance = j * exp(-beta_d * d) + frame.veil.xyz * (1.0 - exp(-frame.beta_b.xyz * d));
    return vec4<f32>(radiance, 1.0);
}

struct SeabedOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) light: vec3<f32>,  // radiance per unit albedo (sun, lamp, attenuation)
    @location(2) haze: vec3<f32>,   // backscatter added along the ray
    @location(3) sun: vec3<f32>,    // the sunlight's share of `light` (caustics only)
};

// The seabed is lit per vertex: every term of `shade` is smooth in position, and the mesh's
// edges are short (`refine.rs`), so interpolating the light costs nothing visible and saves
// the transcendentals per fragment.
@vertex
fn vs_seabed(v: VertexIn) -> SeabedOut {
    var out: SeabedOut;
    out.clip = project(v.pos - frame.camera_pos.xyz);
    out.world = v.pos;
    let haze = shade(v.pos, v.normal, vec3<f32>(0.0), 1.0);
    out.light = shade(v.pos, v.normal, vec3<f32>(1.0), 1.0).rgb - haze.rgb;
    out.haze = haze.rgb;
    out.sun = vec3<f32>(0.0);
    if (CAUSTICS) {
        out.sun = out.light - (shade(v.pos, v.normal, vec3<f32>(1.0), 0.0).rgb - haze.rgb);
    }
    return out;
}

// The seabed (drawn first, with its own pipeline: no tag code runs on it).
@fragment
fn fs_seabed(in: SeabedOut) -> FragmentOut {
    let uv = (in.world.xy - frame.albedo.xy) * frame.albedo.zw;
    let albedo = textureSampleBias(albedo_map, albedo_sampler, uv, -0.5).rgb;
    var out: FragmentOut;
    if (CAUSTICS) {
        let light = in.light + in.sun * (caustic(in.world) - 1.0);
        out.radiance = vec4<f32>(albedo * light + in.haze, 1.0);
    } else {
        out.radiance = vec4<f32>(albedo * in.light + in.haze, 1.0);
    }
    out.id = 0u;
    return out;
}

// Albedo of sediment or growth over a fouled tag cell.
const FOULING_ALBEDO = vec3<f32>(0.42, 0.38, 0.30);

// Whether cell `cell` (-1..8 each) is fouled: bit 10 (v + 1) + (u + 1) of `cover`.
fn fouled(cell: vec2<i32>, cover: vec4<u32>) -> bool {
    let k = u32((cell.y + 1) * 10 + (cell.x + 1));
    return ((cover[k / 32u] >> (k % 32u)) & 1u) == 1u;
}

// The tags (drawn after the seabed, with their own pipeline).
@fragment
fn fs_tag(in: VertexOut) -> FragmentOut {
    let cell = clamp(vec2<i32>(floor(in.uv)), vec2<i32>(-1), vec2<i32>(8));
    var sun_gain = 1.0;
    if (CAUSTICS) {
        sun_gain = caustic(in.world);
    }
    var out: FragmentOut;
    let covered = fouled(cell, in.cover);
    let albedo = select(vec3<f32>(tag_albedo(cell, in.bits)), FOULING_ALBEDO, covered);
    out.radiance = shade(in.world, in.normal, albedo, sun_gain);
    out.id = select(0u, in.material, all(cell >= vec2<i32>(0)) && all(cell <= vec2<i32>(7)) && !covered);
    return out;
}

// ---- marine snow -------------------------------------------------------------------------

struct SnowOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) uv: vec2<f32>,                          // in radii from the centre
    @location(2) @interpolate(flat) look: vec3<f32>,     // x: alpha (coverage); y: albedo; z: stretch
};

// A particle's billboard corner (`renderer.rs`): `normal` carries its alpha, albedo and
// stretch (the capsule swept in one sub-frame of motion blur: half its length over the radius).
@vertex
fn vs_snow(v: VertexIn) -> SnowOut {
    var out: SnowOut;
    out.clip = project(v.pos - frame.camera_pos.xyz);
    out.world = v.pos;
    out.uv = v.uv;
    out.look = v.normal;
    return out;
}

// A particle lit by the lamp and the sun, seen through the water in front of it; blended with
// what is behind it by its coverage.
@fragment
fn fs_snow(in: SnowOut) -> FragmentOut {
    // Inside the capsule: within one radius of the segment |x| <= stretch.
    let d = vec2<f32>(max(abs(in.uv.x) - in.look.z, 0.0), in.uv.y);
    if (dot(d, d) > 1.0) {
        discard;
    }
    let facing = normalize(frame.camera_pos.xyz - in.world);
    var out: FragmentOut;
    out.radiance = vec4<f32>(shade(in.world, facing, vec3<f32>(in.look.y), 1.0).rgb, in.look.x);
    out.id = 0u;
    return out;
}
