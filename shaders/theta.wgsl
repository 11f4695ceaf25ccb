// Family (d): running Hadamard products of shifted scheduling Gram matrices,
// the entries of the periodic CCA kernel Theta (Theorem 3.2):
//   out[j][a, b] = prod_{i=0}^{j} mu_{starts[a]+i} . mu_{starts[b]+i},  j < depth,
// with depth in P.window and k = P.nrows = P.ncols starts; 16x16 tiles.
//
// Bindings (group 0): 0-3 as in kernel_common.wgsl (u_sig and y_sig unused
// but bound, as every family shares the layout), and
//   binding 4  out     storage, read_write  array<real>  depth blocks of k x k, column-major
//   binding 5  starts  storage, read        array<u32>   the k window starts

@group(0) @binding(4) var<storage, read_write> out: array<real>;
@group(0) @binding(5) var<storage, read> starts: array<u32>;

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let a = gid.x;
    let b = gid.y;
    // Keep bindings 0 and 1 in the derived layout (the host binds them).
    _ = u_sig[0];
    _ = y_sig[0];
    if (a >= P.nrows || b >= P.ncols) {
        return;
    }
    let k = P.nrows;
    var run = real(1.0);
    for (var j = 0u; j < P.window; j++) {
        run = run * dot_mu(starts[a] + j, starts[b] + j);
        out[(j * k + b) * k + a] = run;
    }
}
