// Motion blur: adds one sub-frame's scene radiance, times its weight 1 / samples, to the
// exposure's sum (additive blending on the target).

override WEIGHT: f32 = 1.0;

@group(0) @binding(0) var scene_radiance: texture_2d<f32>;

@fragment
fn fs_accumulate(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    return textureLoad(scene_radiance, vec2<i32>(floor(pos.xy)), 0) * WEIGHT;
}
