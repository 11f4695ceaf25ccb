// Shared prelude of every kernel family: the one entry formula of
// src/kernel/mod.rs (Theorems 4.1, 4.2, eq. C.1-C.4), evaluated from the raw
// signals with a running product. The host prepends `alias real = f64;` or
// `alias real = f32;` (f64 needs the adapter's SHADER_F64 feature).
//
// Bind group 0, shared by all families:
//   binding 0  u_sig   storage, read   array<real>  inputs,  sample-major (r per sample)
//   binding 1  y_sig   storage, read   array<real>  outputs, sample-major (l per sample)
//   binding 2  mu_sig  storage, read   array<real>  scheduling, sample-major (m per sample)
//   binding 3  P       uniform         Params       the kernel spec and the band
// Each family adds its own bindings from 4 on (see its file).

struct Params {
    window: u32,      // w
    col_shift: u32,   // s: column b is read at b + s
    const_u: u32,     // 1: the u part drops the factor at its own time (constant B~)
    const_y: u32,     // 1: the y part drops it (constant K)
    c_factor: u32,    // 1: multiply by mu_{a+w}.mu_{b+s+w} (parameter-varying C)
    feedthrough: u32, // 0 none, 1 constant D, 2 parameter-varying D
    r: u32,
    l: u32,
    m: u32,
    row0: u32,        // first kernel row of the band
    col0: u32,        // first kernel column of the band
    nrows: u32,       // rows in the band
    ncols: u32,       // columns in the band
    size: u32,        // kernel size N~ (rows summed over by the product family)
    krows: u32,       // rows of alpha (product family)
    pad: u32,
}

@group(0) @binding(0) var<storage, read> u_sig: array<real>;
@group(0) @binding(1) var<storage, read> y_sig: array<real>;
@group(0) @binding(2) var<storage, read> mu_sig: array<real>;
@group(0) @binding(3) var<uniform> P: Params;

fn dot_u(a: u32, b: u32) -> real {
    var s = real(0.0);
    for (var i = 0u; i < P.r; i++) {
        s += u_sig[a * P.r + i] * u_sig[b * P.r + i];
    }
    return s;
}

fn dot_y(a: u32, b: u32) -> real {
    var s = real(0.0);
    for (var i = 0u; i < P.l; i++) {
        s += y_sig[a * P.l + i] * y_sig[b * P.l + i];
    }
    return s;
}

fn dot_mu(a: u32, b: u32) -> real {
    var s = real(0.0);
    for (var i = 0u; i < P.m; i++) {
        s += mu_sig[a * P.m + i] * mu_sig[b * P.m + i];
    }
    return s;
}

// G[a, b]: the same operations in the same order as KernelData::entry.
fn kernel_entry(a: u32, b0: u32) -> real {
    let b = b0 + P.col_shift;
    let w = P.window;
    var run = real(1.0);
    if (P.c_factor != 0u) {
        run = dot_mu(a + w, b + w);
    }
    var acc = real(0.0);
    if (P.feedthrough == 1u) {
        acc = dot_u(a + w, b + w);
    } else if (P.feedthrough == 2u) {
        acc = dot_u(a + w, b + w) * dot_mu(a + w, b + w);
    }
    for (var jj = 0u; jj < w; jj++) {
        let j = w - 1u - jj;
        let uu = dot_u(a + j, b + j);
        let yy = dot_y(a + j, b + j);
        let incl = run * dot_mu(a + j, b + j);
        var pu = incl;
        if (P.const_u != 0u) {
            pu = run;
        }
        var py = incl;
        if (P.const_y != 0u) {
            py = run;
        }
        acc += pu * uu + py * yy;
        run = incl;
    }
    return acc;
}
