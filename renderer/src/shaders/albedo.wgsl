// Seabed albedo, baked once per scene into a mipmapped texture (`albedo.rs`): the procedural,
// seeded sand / rock / mud evaluated at each texel centre with the texel as its footprint
// (octaves finer than a texel fade out before they alias), then each mip level the 2x2 box
// average of the level below. The scene pass samples the result trilinearly.

struct Bake {
    origin: vec2<f32>,   // world xy of the texture's corner (texel (0, 0) starts here)
    texel: f32,          // texel side, m: also the footprint the albedo is band-limited to
    unused: f32,
    seed: vec4<u32>,     // x: texture seed, low word; y: pcg(high word); zw unused
};

@group(0) @binding(0) var<uniform> bake: Bake;
// fs_probe only: one world point (xy) per texel of a row.
@group(0) @binding(1) var points: texture_2d<f32>;
// fs_downsample only: the level below the one being written.
@group(0) @binding(2) var finer: texture_2d<f32>;

// The seabed texture (0 sand, 1 rock, 2 mud), fixed per pipeline.
override TEXTURE: u32 = 0u;

// ---- seeded procedural noise -------------------------------------------------------------

fn hash_cell(i: vec2<i32>, layer: u32) -> u32 {
    // bake.seed.y is pcg(seed high word), mixed once on the CPU.
    let seed = bake.seed.x ^ bake.seed.y ^ (layer * 0x9e3779b9u);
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

fn albedo(p: vec2<f32>, fw: f32) -> vec3<f32> {
    if (TEXTURE == 1u) {
        return rock(p, fw);
    } else if (TEXTURE == 2u) {
        return mud(p, fw);
    }
    return sand(p, fw);
}

// Level 0: texel (i, j) holds the albedo at its centre, origin + (i + 0.5, j + 0.5) * texel.
@fragment
fn fs_bake(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    return vec4<f32>(albedo(bake.origin + pos.xy * bake.texel, bake.texel), 1.0);
}

// Tests: the albedo at given world points, same footprint and quantisation as the bake.
@fragment
fn fs_probe(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    let p = textureLoad(points, vec2<i32>(floor(pos.xy)), 0).xy;
    return vec4<f32>(albedo(p, bake.texel), 1.0);
}

// Level k from level k - 1: the 2x2 box average (level sizes are even down to the last).
@fragment
fn fs_downsample(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    let i = 2 * vec2<i32>(floor(pos.xy));
    let sum = textureLoad(finer, i, 0) + textureLoad(finer, i + vec2<i32>(1, 0), 0)
        + textureLoad(finer, i + vec2<i32>(0, 1), 0) + textureLoad(finer, i + vec2<i32>(1, 1), 0);
    return 0.25 * sum;
}
