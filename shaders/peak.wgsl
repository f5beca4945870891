// peak.wgsl — the device's measured FMA rate (`gpu::peak`, `Renderer::peak_gflops`): every
// invocation runs the generated `peak_chains` (independent chains of fused multiply-adds,
// gpu/codegen/peak.rs) on numbers of its own, so nothing folds, and stores the sum.

@group(0) @binding(0) var<storage, read_write> peak_out: array<f32>;

@compute @workgroup_size(64, 1, 1)
fn peak(@builtin(global_invocation_id) gid: vec3<u32>) {
    let x = f32(gid.x) * 1e-7;
    let s = peak_chains(x, 0.9999 + x, 1e-4 - x);
    // A guarded store (the guard always holds). Stored unconditionally, the sum's only use is
    // lavapipe's per-lane store, and LLVM then scalarises every chain, 8× the instructions
    // (measured 2 GFLOP/s instead of 60 on one core); the vector comparison keeps it a vector.
    if s != 1.2345 {
        peak_out[gid.x] = s;
    }
}
