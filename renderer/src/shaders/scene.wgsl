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
};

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
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) @interpolate(flat) material: u32,
    @location(4) @interpolate(flat) bits: vec2<u32>,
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
// `normal` at `world`.
fn shade(world: vec3<f32>, normal: vec3<f32>, albedo: vec3<f32>) -> vec4<f32> {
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
    let j = albedo / 3.14159265 * (lamp + sun) * frame.beta_b.w;
    let radiance = j * exp(-beta_d * d) + frame.veil.xyz * (1.0 - exp(-frame.beta_b.xyz * d));
    return vec4<f32>(radiance, 1.0);
}

struct SeabedOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) light: vec3<f32>,  // radiance per unit albedo (sun, lamp, attenuation)
    @location(2) haze: vec3<f32>,   // backscatter added along the ray
};

// The seabed is lit per vertex: every term of `shade` is smooth in position, and the mesh's
// edges are short (`refine.rs`), so interpolating the light costs nothing visible and saves
// the transcendentals per fragment.
@vertex
fn vs_seabed(v: VertexIn) -> SeabedOut {
    var out: SeabedOut;
    out.clip = project(v.pos - frame.camera_pos.xyz);
    out.world = v.pos;
    let haze = shade(v.pos, v.normal, vec3<f32>(0.0));
    out.light = shade(v.pos, v.normal, vec3<f32>(1.0)).rgb - haze.rgb;
    out.haze = haze.rgb;
    return out;
}

// The seabed (drawn first, with its own pipeline: no tag code runs on it).
@fragment
fn fs_seabed(in: SeabedOut) -> FragmentOut {
    let uv = (in.world.xy - frame.albedo.xy) * frame.albedo.zw;
    let albedo = textureSampleBias(albedo_map, albedo_sampler, uv, -0.5).rgb;
    var out: FragmentOut;
    out.radiance = vec4<f32>(albedo * in.light + in.haze, 1.0);
    out.id = 0u;
    return out;
}

// The tags (drawn after the seabed, with their own pipeline).
@fragment
fn fs_tag(in: VertexOut) -> FragmentOut {
    let cell = clamp(vec2<i32>(floor(in.uv)), vec2<i32>(-1), vec2<i32>(8));
    var out: FragmentOut;
    out.radiance = shade(in.world, in.normal, vec3<f32>(tag_albedo(cell, in.bits)));
    out.id = select(0u, in.material, all(cell >= vec2<i32>(0)) && all(cell <= vec2<i32>(7)));
    return out;
}
