// Scene pass: the seabed and the tags seen by the undistorted ("wide") pinhole, lit by the sun
// and the lamp, seen through the water (Akkaynak & Treibitz 2018). Writes linear radiance
// (already times the exposure) and the landmark id (0, or landmark + 1 on a tag's black square).

struct Frame {
    clip_from_rel: mat4x4<f32>,  // clip coordinates from (world point - camera centre)
    camera_pos: vec4<f32>,       // camera centre in W
    axis: vec4<f32>,             // optical axis in W; w: lamp intensity I0
    beta_d: vec4<f32>,           // rgb: attenuation 1/m; w: lamp beam exponent
    beta_b: vec4<f32>,           // rgb: backscatter 1/m; w: exposure
    veil: vec4<f32>,             // rgb: veiling light at this camera depth; w: sun at the surface
    params: vec4<u32>,           // x: unused (see TEXTURE); y, z: texture seed; w: mixed seed
    extra: vec4<f32>,            // x: how far tags are pulled towards the camera in depth, m
};

@group(0) @binding(0) var<uniform> frame: Frame;

// The seabed texture (0 sand, 1 rock, 2 mud), fixed per pipeline: lavapipe runs every side of a
// branch (masked), so a per-fragment choice would pay for all three textures.
override TEXTURE: u32 = 0u;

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
    let clip = frame.clip_from_rel * vec4<f32>(rel, 1.0);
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

// ---- seeded procedural noise -------------------------------------------------------------

fn pcg(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn hash_cell(i: vec2<i32>, layer: u32) -> u32 {
    // frame.params.w is pcg(seed high word): one more pcg per lookup would cost 30%.
    let seed = frame.params.y ^ frame.params.w ^ (layer * 0x9e3779b9u);
    return pcg(bitcast<u32>(i.x) ^ pcg(bitcast<u32>(i.y) ^ seed));
}

fn unit(h: u32) -> f32 {
    return f32(h >> 8u) / 16777216.0;
}

// Value noise in [0, 1], C2 (quintic fade).
fn vnoise(p: vec2<f32>, layer: u32) -> f32 {
    let i = floor(p);
    let f = p - i;
    let u = f * f * f * (f * (f * 6.0 - 15.0) + 10.0);
    let c = vec2<i32>(i);
    let a = unit(hash_cell(c, layer));
    let b = unit(hash_cell(c + vec2<i32>(1, 0), layer));
    let d = unit(hash_cell(c + vec2<i32>(0, 1), layer));
    let e = unit(hash_cell(c + vec2<i32>(1, 1), layer));
    return mix(mix(a, b, u.x), mix(d, e, u.x), u.y);
}

// 0 for features finer than the footprint `fw` (m per texel), 1 from three footprints up:
// fading octaves out before they alias.
fn band(wavelength: f32, fw: f32) -> f32 {
    return clamp(0.5 * wavelength / fw - 0.5, 0.0, 1.0);
}

// Multi-octave value noise, centred, in about [-1, 1].
fn octaves(p: vec2<f32>, wavelength0: f32, n: u32, gain: f32, layer: u32, fw: f32) -> f32 {
    var sum = 0.0;
    var norm = 0.0;
    var amp = 1.0;
    var wl = wavelength0;
    for (var k = 0u; k < n; k = k + 1u) {
        let weight = band(wl, fw);
        if (weight > 0.0) {
            sum = sum + amp * weight * (2.0 * vnoise(p / wl, layer + k) - 1.0);
        }
        norm = norm + amp;
        amp = amp * gain;
        wl = wl * 0.5;
    }
    return sum / norm;
}

// Worley noise on cells of unit size: x = distance to the nearest feature point, y = to the
// second nearest, z = a random number of the nearest point's cell.
fn cells(p: vec2<f32>, layer: u32) -> vec3<f32> {
    let base = vec2<i32>(floor(p));
    var f1 = 9.0;
    var f2 = 9.0;
    var id = 0.0;
    for (var dy = -1; dy <= 1; dy = dy + 1) {
        for (var dx = -1; dx <= 1; dx = dx + 1) {
            let c = base + vec2<i32>(dx, dy);
            let h = hash_cell(c, layer);
            let q = vec2<f32>(c) + vec2<f32>(unit(h), unit(pcg(h)));
            let dist = length(p - q);
            if (dist < f1) {
                f2 = f1;
                f1 = dist;
                id = unit(pcg(h ^ 0x5bd1e995u));
            } else if (dist < f2) {
                f2 = dist;
            }
        }
    }
    return vec3<f32>(f1, f2, id);
}

// ---- seabed albedo -----------------------------------------------------------------------

// Millimetre-to-centimetre grit: strong value noise over the finest octaves, the texture a
// feature tracker locks onto at 2-5 m altitude.
fn grit(p: vec2<f32>, layer: u32, fw: f32) -> f32 {
    return 0.6 * octaves(p, 0.03, 3u, 0.8, layer, fw) + 0.4 * octaves(p, 0.006, 2u, 0.8, layer + 8u, fw);
}

fn sand(p: vec2<f32>, fw: f32) -> vec3<f32> {
    let patches = octaves(p, 4.0, 4u, 0.55, 10u, fw);
    let angle = 6.2831853 * unit(hash_cell(vec2<i32>(0, 0), 30u));
    let dir = vec2<f32>(cos(angle), sin(angle));
    let phase = 6.2831853 * dot(p, dir) / 0.7 + 4.0 * vnoise(p / 3.0, 31u);
    let trough = smoothstep(0.55, 1.0, sin(phase)) * band(0.7, fw) * (0.6 + 0.8 * vnoise(p / 1.5, 32u));
    var albedo = vec3<f32>(0.70, 0.62, 0.50) * (1.0 + 0.30 * patches + 0.45 * grit(p, 20u, fw));
    albedo = albedo * (1.0 - 0.16 * trough) + vec3<f32>(-0.02, -0.01, 0.01) * trough;
    // Shell fragments and dark grains, 1-2 cm, denser in the ripple troughs.
    let s = cells(p / 0.06, 40u);
    let r = 0.10 + 0.18 * fract(s.z * 7.0);
    let edge = fw / 0.06;
    let density = 0.03 + 0.10 * trough + 0.05 * max(patches, 0.0);
    let speck = (1.0 - smoothstep(r - edge, r + edge, s.x)) * step(s.z, density);
    let speck_colour = select(vec3<f32>(0.28, 0.25, 0.21), vec3<f32>(0.92, 0.88, 0.80), fract(s.z * 31.0) < 0.4);
    return mix(albedo, speck_colour, speck);
}

fn rock(p: vec2<f32>, fw: f32) -> vec3<f32> {
    // Gravel and sediment between the stones.
    let g = cells(p / 0.05, 45u);
    let gravel = 0.85 + 0.3 * g.z - 0.12 * (1.0 - smoothstep(0.0, 0.2 + fw / 0.05, g.y - g.x));
    let sediment = vec3<f32>(0.48, 0.44, 0.36) * gravel * (1.0 + 0.3 * grit(p, 50u, fw));
    // Stones: Worley cells on a warped domain, so their outlines are irregular.
    let warp = vec2<f32>(vnoise(p / 0.25, 55u), vnoise(p / 0.25, 56u)) - 0.5;
    let c = cells((p + 0.12 * warp) / 0.4, 60u);
    let gap = c.y - c.x;
    let edge = fw / 0.4;
    let is_stone = step(0.3, c.z);
    let body = smoothstep(0.04 - edge, 0.16 + edge, gap) * is_stone;
    // Rounded tops: brighter towards the middle of each stone, darker at its rim.
    let dome = 0.65 + 0.35 * smoothstep(0.0, 0.6, gap);
    let tint = mix(vec3<f32>(0.32, 0.30, 0.28), vec3<f32>(0.62, 0.55, 0.46), fract(c.z * 17.0));
    let stone = tint * dome * (1.0 + 0.35 * octaves(p, 0.2, 3u, 0.6, 70u, fw) + 0.35 * grit(p, 75u, fw));
    var albedo = mix(sediment, stone, body);
    let growth = smoothstep(0.2, 0.5, octaves(p, 0.25, 4u, 0.55, 80u, fw)) * body;
    let growth_colour = select(vec3<f32>(0.60, 0.36, 0.38), vec3<f32>(0.36, 0.46, 0.26), fract(c.z * 5.0) > 0.5);
    albedo = mix(albedo, growth_colour * (0.8 + 0.4 * vnoise(p / 0.01, 85u)), 0.75 * growth);
    return albedo;
}

fn mud(p: vec2<f32>, fw: f32) -> vec3<f32> {
    var albedo = vec3<f32>(0.42, 0.37, 0.27)
        * (1.0 + 0.20 * octaves(p, 2.0, 4u, 0.55, 90u, fw) + 0.25 * grit(p, 100u, fw));
    // Burrows: dark holes with a paler raised rim.
    let c = cells(p / 0.35, 110u);
    let edge = fw / 0.35;
    let r = 0.03 + 0.06 * fract(c.z * 13.0);
    let is_burrow = step(c.z, 0.25);
    let hole = (1.0 - smoothstep(r - edge, r + edge, c.x)) * is_burrow;
    let rim = smoothstep(r, r + 0.03, c.x) * (1.0 - smoothstep(r + 0.05, r + 0.16, c.x)) * is_burrow;
    albedo = albedo * (1.0 - 0.75 * hole) * (1.0 + 0.22 * rim);
    // Worm trails: short stretches of a level set of a smooth noise.
    let t = abs(vnoise(p / 0.4, 120u) - 0.5);
    let segment = smoothstep(0.55, 0.7, vnoise(p / 0.8, 125u));
    let trail = (1.0 - smoothstep(0.006, 0.006 + fw / 0.4, t)) * segment;
    return albedo * (1.0 - 0.35 * trail);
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

// The seabed (drawn first, with its own pipeline: no tag code runs on it).
@fragment
fn fs_seabed(in: VertexOut) -> FragmentOut {
    // Footprint of one texel on the seabed (m).
    let fw = max(max(length(dpdx(in.world.xy)), length(dpdy(in.world.xy))), 1e-5);
    let p = in.world.xy;
    var albedo: vec3<f32>;
    if (TEXTURE == 1u) {
        albedo = rock(p, fw);
    } else if (TEXTURE == 2u) {
        albedo = mud(p, fw);
    } else {
        albedo = sand(p, fw);
    }
    var out: FragmentOut;
    out.radiance = shade(in.world, in.normal, albedo);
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
