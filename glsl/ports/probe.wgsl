// tests/test_ports.py's kernel for caustics_mapping.wgsl (appended to it): one query a
// workgroup, as probe_gl.glsl runs the GLSL.
struct CausticsQuery { cell: vec4<i32>, at: vec4<f32>, grad: vec4<f32> }  // at: frac, time
struct CausticsResult { exact: vec4<f32>, filtered: vec4<f32>, tile: vec4<i32> }
@group(1) @binding(0) var<storage, read> queries: array<CausticsQuery>;
@group(1) @binding(1) var<storage, read_write> results: array<CausticsResult>;

@compute @workgroup_size(1)
fn main(@builtin(workgroup_id) group: vec3<u32>) {
    let q = queries[group.x];
    results[group.x] = CausticsResult(
        vec4<f32>(caustics_irradiance(q.cell.xy, q.at.xy, q.at.z), 0.0),
        vec4<f32>(caustics_irradiance_filtered(q.cell.xy, q.at.xy, q.at.z, q.grad.xy, q.grad.zw), 0.0),
        vec4<i32>(caustics_tile(q.cell.xy, caustics.caustics_seed), 0, 0, 0));
}
