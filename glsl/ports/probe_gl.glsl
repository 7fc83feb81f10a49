// The GLSL reference of tests/test_ports.py (after #version 430 and the library): one
// query a workgroup, as probe.hlsl and probe.wgsl run the ports.
layout(local_size_x = 1) in;
struct CausticsQuery { ivec4 cell; vec4 at; vec4 grad; };  // at: frac, time; grad: dx, dy
struct CausticsResult { vec4 exact; vec4 filtered; ivec4 tile; };
layout(std430, binding = 0) readonly buffer caustics_queries { CausticsQuery queries[]; };
layout(std430, binding = 1) writeonly buffer caustics_results { CausticsResult results[]; };
void main() {
    CausticsQuery q = queries[gl_WorkGroupID.x];
    results[gl_WorkGroupID.x] = CausticsResult(
        vec4(caustics_irradiance(q.cell.xy, q.at.xy, q.at.z), 0.0),
        vec4(caustics_irradiance_filtered(q.cell.xy, q.at.xy, q.at.z, q.grad.xy, q.grad.zw), 0.0),
        ivec4(caustics_tile(q.cell.xy, caustics_seed), 0, 0, 0));
}
