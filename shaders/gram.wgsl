// Family (a): a band of the kernel G[row0 .. row0+nrows, col0 .. col0+ncols]
// (Theorem 4.2, eq. C.1-C.4, any window and structure), one invocation per
// entry, 16x16 workgroup tiles over the band.
//
// Bindings (group 0): 0-3 as in kernel_common.wgsl, and
//   binding 4  out  storage, read_write  array<real>  nrows x ncols, column-major

@group(0) @binding(4) var<storage, read_write> out: array<real>;

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    let j = gid.y;
    if (i >= P.nrows || j >= P.ncols) {
        return;
    }
    out[j * P.nrows + i] = kernel_entry(P.row0 + i, P.col0 + j);
}
