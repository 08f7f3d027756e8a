// Motion blur: one sub-frame's scene radiance, added to the exposure's sum times the blend
// constant (the sub-frame's weight).

@group(0) @binding(0) var scene_radiance: texture_2d<f32>;

@fragment
fn fs_accumulate(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    return textureLoad(scene_radiance, vec2<i32>(floor(pos.xy)), 0);
}
