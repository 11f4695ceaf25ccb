// Family (c): selected rows of the kernel, G[rows[i], col0 .. col0+ncols]
// (row selection and low-rank methods), 16x16 workgroup tiles.
//
// Bindings (group 0): 0-3 as in kernel_common.wgsl, and
//   binding 4  out   storage, read_write  array<real>  nrows x ncols, column-major
//   binding 5  rows  storage, read        array<u32>   the nrows kernel rows wanted

@group(0) @binding(4) var<storage, read_write> out: array<real>;
@group(0) @binding(5) var<storage, read> rows: array<u32>;

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    let j = gid.y;
    if (i >= P.nrows || j >= P.ncols) {
        return;
    }
    out[j * P.nrows + i] = kernel_entry(rows[i], P.col0 + j);
}
