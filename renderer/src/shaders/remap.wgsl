// Remap pass (the sensor): for each output pixel, the mean of its supersample² scene texels (the scene pass
// drew them already distorted) and the id at its centre, then vignetting (from a
// CPU-made table of nekton-geom's model), tone curve, seeded shot + read noise and 8-bit
// quantisation.

struct Remap {
    size: vec4<u32>,    // x, y: output size; z: supersample
    noise: vec4<f32>,   // x: read std (DN); y: shot gain (DN); z: 1 / gamma
    seed: vec4<u32>,    // x, y: this frame's noise seed; z: pcg(x ^ pcg(y)), mixed once on the CPU
    gains: vec4<f32>,   // rgb: white balance
};

@group(0) @binding(0) var<uniform> remap: Remap;
@group(0) @binding(1) var vignetting: texture_2d<f32>;  // -1 where the pixel centre does not undistort
@group(0) @binding(2) var scene_radiance: texture_2d<f32>;
@group(0) @binding(3) var scene_ids: texture_2d<u32>;

// Whether the scene is supersampled (fixed per pipeline: lavapipe runs both sides of any
// branch, so the loop is compiled out at 1 texel per pixel).
override SUPERSAMPLED: bool = true;

// (0, 1]: never 0, so the logarithm of Box-Muller is finite.
fn unit_open(h: u32) -> f32 {
    return (f32(h >> 8u) + 1.0) / 16777216.0;
}

struct FragmentOut {
    @location(0) colour: vec4<f32>,
    @location(1) id: u32,
};

@fragment
fn fs_main(@builtin(position) pos: vec4<f32>) -> FragmentOut {
    var out: FragmentOut;
    let ij = vec2<i32>(floor(pos.xy));
    let vignette = textureLoad(vignetting, ij, 0).x;
    if (vignette < 0.0) {
        out.colour = vec4<f32>(0.0, 0.0, 0.0, 1.0);
        out.id = 0u;
        return out;
    }
    let n = remap.size.z;
    let corner = ij * i32(n);
    var sum = vec3<f32>(0.0);
    if (SUPERSAMPLED) {
        for (var b = 0; b < i32(n); b = b + 1) {
            for (var a = 0; a < i32(n); a = a + 1) {
                sum = sum + textureLoad(scene_radiance, corner + vec2<i32>(a, b), 0).rgb;
            }
        }
    } else {
        sum = textureLoad(scene_radiance, ij, 0).rgb;
    }
    let linear = max(sum / f32(n * n) * vignette * remap.gains.rgb, vec3<f32>(0.0));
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
    // The id of the texel at the pixel centre; with an even supersampling no texel is centred,
    // so alternate between the two diagonal neighbours of the centre (unbiased on average).
    let odd = select(0, (ij.x + ij.y) & 1, (n & 1u) == 0u);
    out.id = textureLoad(scene_ids, corner + vec2<i32>(i32(n / 2u) - odd), 0).x;
    return out;
}
