// tests/test_ports.py's kernel for caustics_mapping.hlsl (appended to it): one query a
// thread group, as probe_gl.glsl runs the GLSL.
struct CausticsQuery { int4 cell; float4 at; float4 grad; };  // at: frac, time; grad: dx, dy
struct CausticsResult { float4 exact; float4 filtered; int4 tile; };
StructuredBuffer<CausticsQuery> queries : register(t0, space1);
RWStructuredBuffer<CausticsResult> results : register(u1, space1);

[numthreads(1, 1, 1)]
void main(uint3 group : SV_GroupID)
{
    CausticsQuery q = queries[group.x];
    CausticsResult r;
    r.exact = float4(caustics_irradiance(q.cell.xy, q.at.xy, q.at.z), 0.0f);
    r.filtered = float4(caustics_irradiance_filtered(q.cell.xy, q.at.xy, q.at.z, q.grad.xy,
                                                     q.grad.zw), 0.0f);
    r.tile = int4(caustics_tile(q.cell.xy, caustics_seed), 0, 0, 0);
    results[group.x] = r;
}
