// Family (e): the Gram matrix of a primal (explicit Kronecker) regressor,
// G += Phi[:, col0 .. col0+ncols] Phi[:, col0 .. col0+ncols]^T, with Phi never
// stored: each entry is evaluated from the raw signals by the row table of
// src/kernel/primal.rs,
//   Phi[row, k] = s_{k+t}[c] * prod_f mu_{k+t_f}[i_f]   (s = u or y).
// A 16x16 workgroup owns a 16x16 tile of G; per step of 16 sample columns it
// evaluates the 16 rows of its tile's Phi rows and columns into workgroup
// memory (each entry ~w multiplications) and accumulates their products.
// The host dispatches one column chunk after another in one compute pass;
// each invocation adds its partial sum to its own entry of `out`.
//
// Bindings (group 0): 0-3 as in kernel_common.wgsl, and
//   binding 4  out   storage, read_write  array<real>  nrows x nrows, column-major
//   binding 5  desc  storage, read        array<u32>   nrows x krows: part, channel,
//                    time offset, factor count, then (time offset, mu index) pairs
// Params: nrows = rows of Phi (targets included), krows = u32 per row of desc,
// col0 / ncols = the sample columns of this dispatch.

@group(0) @binding(4) var<storage, read_write> out: array<real>;
@group(0) @binding(5) var<storage, read> desc: array<u32>;

const TILE: u32 = 16u;

var<workgroup> rows_i: array<array<real, 16>, 16>;
var<workgroup> rows_j: array<array<real, 16>, 16>;

fn phi(row: u32, k: u32) -> real {
    if (row >= P.nrows) {
        return real(0.0);
    }
    let base = row * P.krows;
    let t = k + desc[base + 2u];
    let c = desc[base + 1u];
    var v = real(0.0);
    if (desc[base] == 0u) {
        v = u_sig[t * P.r + c];
    } else {
        v = y_sig[t * P.l + c];
    }
    let nf = desc[base + 3u];
    for (var f = 0u; f < nf; f++) {
        v *= mu_sig[(k + desc[base + 4u + 2u * f]) * P.m + desc[base + 5u + 2u * f]];
    }
    return v;
}

@compute @workgroup_size(16, 16)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let i = wid.x * TILE + lid.x;
    let j = wid.y * TILE + lid.y;
    var acc = real(0.0);
    for (var k0 = 0u; k0 < P.ncols; k0 += TILE) {
        // Thread (x, y) evaluates row x of the tile at sample column k0 + y.
        let k = k0 + lid.y;
        var a = real(0.0);
        var b = real(0.0);
        if (k < P.ncols) {
            a = phi(wid.x * TILE + lid.x, P.col0 + k);
            b = phi(wid.y * TILE + lid.x, P.col0 + k);
        }
        // Stored column by column ([sample][row]): in the products below
        // the 16 threads of a half-warp read 16 consecutive words of
        // rows_i (row-major [row][sample] put them 128 bytes apart, one
        // memory bank: a 16-way conflict) and one word of rows_j.
        rows_i[lid.y][lid.x] = a;
        rows_j[lid.y][lid.x] = b;
        workgroupBarrier();
        for (var kk = 0u; kk < TILE; kk++) {
            acc += rows_i[kk][lid.x] * rows_j[kk][lid.y];
        }
        workgroupBarrier();
    }
    if (i < P.nrows && j < P.nrows) {
        out[j * P.nrows + i] += acc;
    }
}
