// Remap pass: for each output (distorted) pixel, look up where its ray lands in the wide
// undistorted image (a CPU-made table from nekton-geom's model), average supersample² bilinear
// samples over the pixel's footprint, take the id nearest, then vignetting, tone curve, seeded
// shot + read noise and 8-bit quantisation.

struct Remap {
    size: vec4<u32>,    // x, y: output size; z: supersample; w: wide width
    noise: vec4<f32>,   // x: read std (DN); y: shot gain (DN); z: 1 / gamma; w: wide height
    seed: vec4<u32>,    // x, y: this frame's noise seed; z: pcg(x ^ pcg(y)), mixed once on the CPU
    gains: vec4<f32>,   // rgb: white balance
};

@group(0) @binding(0) var<uniform> remap: Remap;
@group(0) @binding(1) var lut: texture_2d<f32>;
@group(0) @binding(2) var wide: texture_2d<f32>;
@group(0) @binding(3) var wide_sampler: sampler;
@group(0) @binding(4) var wide_ids: texture_2d<u32>;

// Whether the wide image is supersampled (fixed per pipeline): at 1 texel per pixel the
// footprint average is the single tap at the LUT position, and the footprint's two LUT loads
// (a large share of this pass on lavapipe, which runs both sides of any branch) are skipped.
override SUPERSAMPLED: bool = true;

@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    // One triangle covering the viewport.
    let x = f32((i << 1u) & 2u);
    let y = f32(i & 2u);
    return vec4<f32>(2.0 * x - 1.0, 1.0 - 2.0 * y, 0.0, 1.0);
}

fn pcg(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

// (0, 1]: never 0, so the logarithm of Box-Muller is finite.
fn unit_open(h: u32) -> f32 {
    return (f32(h >> 8u) + 1.0) / 16777216.0;
}

// The wide-image position of output pixel `p`'s LUT entry, or `fallback` if invalid.
fn lut_at(p: vec2<i32>, fallback: vec2<f32>) -> vec2<f32> {
    let e = textureLoad(lut, p, 0);
    return select(fallback, e.xy, e.w > 0.5);
}

struct FragmentOut {
    @location(0) colour: vec4<f32>,
    @location(1) id: u32,
};

@fragment
fn fs_main(@builtin(position) pos: vec4<f32>) -> FragmentOut {
    var out: FragmentOut;
    let ij = vec2<i32>(floor(pos.xy));
    let e = textureLoad(lut, ij, 0);
    if (e.w < 0.5) {
        out.colour = vec4<f32>(0.0, 0.0, 0.0, 1.0);
        out.id = 0u;
        return out;
    }
    let s = f32(remap.size.z);
    let wide_size = vec2<f32>(f32(remap.size.w), remap.noise.w);
    let n = remap.size.z;
    var sum = vec3<f32>(0.0);
    if (SUPERSAMPLED) {
        let size = vec2<i32>(remap.size.xy);
        // Footprint of this output pixel in wide texels: the LUT's finite differences (forward,
        // or backward at the last column / row).
        let sx = select(1, -1, ij.x + 1 >= size.x);
        let sy = select(1, -1, ij.y + 1 >= size.y);
        let jx = (lut_at(ij + vec2<i32>(sx, 0), e.xy + vec2<f32>(f32(sx) * s, 0.0)) - e.xy) * f32(sx);
        let jy = (lut_at(ij + vec2<i32>(0, sy), e.xy + vec2<f32>(0.0, f32(sy) * s)) - e.xy) * f32(sy);
        for (var b = 0u; b < n; b = b + 1u) {
            for (var a = 0u; a < n; a = a + 1u) {
                let o = (vec2<f32>(f32(a), f32(b)) + 0.5) / s - 0.5;
                let q = e.xy + jx * o.x + jy * o.y;
                sum = sum + textureSampleLevel(wide, wide_sampler, q / wide_size, 0.0).rgb;
            }
        }
    } else {
        sum = textureSampleLevel(wide, wide_sampler, e.xy / wide_size, 0.0).rgb;
    }
    let linear = max(sum / f32(n * n) * e.z * remap.gains.rgb, vec3<f32>(0.0));
    let dn = 255.0 * pow(min(linear, vec3<f32>(1.0)), vec3<f32>(remap.noise.z));
    // Seeded Gaussian noise: four uniforms per pixel from (pixel, frame seed), Box-Muller.
    let h0 = pcg(u32(ij.x) ^ pcg(u32(ij.y) ^ remap.seed.z));
    let h1 = pcg(h0);
    let h2 = pcg(h1);
    let h3 = pcg(h2);
    let r0 = sqrt(-2.0 * log(unit_open(h0)));
    let r1 = sqrt(-2.0 * log(unit_open(h2)));
    let t0 = 6.2831853 * unit_open(h1);
    let t1 = 6.2831853 * unit_open(h3);
    let gauss = vec3<f32>(r0 * cos(t0), r0 * sin(t0), r1 * cos(t1));
    let sigma = sqrt(remap.noise.x * remap.noise.x + remap.noise.y * dn);
    let q = clamp(round(dn + sigma * gauss), vec3<f32>(0.0), vec3<f32>(255.0));
    out.colour = vec4<f32>(q / 255.0, 1.0);
    out.id = textureLoad(wide_ids, vec2<i32>(floor(e.xy)), 0).x;
    return out;
}
