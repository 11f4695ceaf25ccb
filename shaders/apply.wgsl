// Family (b): the fused kernel product out = alpha . G[row0 .. row0+nrows, cols]
// for columns col0 .. col0+ncols (LPV-PBSIDopt's Gamma K Z0 = alpha0 . sum_j H_ij,
// Lemma 4.2), without storing any N~ x N~ matrix: each invocation owns one
// column b and a chunk of up to 8 rows of alpha, and sums over the nrows
// kernel rows a of this band (the host adds the bands of a).
//
// Bindings (group 0): 0-3 as in kernel_common.wgsl, and
//   binding 4  alpha  storage, read        array<real>  krows x nrows, row-major (alpha[:, row0..])
//   binding 5  out    storage, read_write  array<real>  krows x ncols, row-major
// Dispatch: x over columns (workgroups of 64), y over row chunks of 8.

@group(0) @binding(4) var<storage, read> alpha: array<real>;
@group(0) @binding(5) var<storage, read_write> out: array<real>;

const CHUNK: u32 = 8u;

@compute @workgroup_size(64, 1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let j = gid.x;
    if (j >= P.ncols) {
        return;
    }
    let first = gid.y * CHUNK;
    if (first >= P.krows) {
        return;
    }
    let count = min(CHUNK, P.krows - first);
    var acc: array<real, 8>;
    for (var t = 0u; t < CHUNK; t++) {
        acc[t] = real(0.0);
    }
    for (var a = 0u; a < P.nrows; a++) {
        let g = kernel_entry(P.row0 + a, P.col0 + j);
        for (var t = 0u; t < count; t++) {
            acc[t] += alpha[(first + t) * P.nrows + a] * g;
        }
    }
    for (var t = 0u; t < count; t++) {
        out[(first + t) * P.ncols + j] = acc[t];
    }
}
