//! The primal regressor's two descriptions agree: the row table that the
//! GPU evaluates entry by entry (`PrimalLayout::entry`) and the Kronecker
//! runs that the CPU fills column by column (`PrimalLayout::block`), for
//! every structure, with and without feed-through and targets. Both compute
//! each entry as a product of the same ≤ w + 2 numbers in a different
//! order: equal to a few ulps (1e-14 relative to the entry's size).

use lpvsid::cases::Verdult;
use lpvsid::kernel::{FeedThrough, KernelData, PrimalLayout, PrimalSpec};

#[test]
fn row_table_and_kronecker_fill_agree() {
    let exp = Verdult::builtin().generate(300, Some(40.0), 2).unwrap();
    let kd = KernelData::new(&exp.train);
    let mut checked = 0;
    for window in [1, 2, 3] {
        for (const_u, const_y, c_factor) in [(false, false, false), (true, true, false), (false, true, true), (true, false, true)] {
            for feedthrough in [FeedThrough::None, FeedThrough::Constant, FeedThrough::Varying] {
                for targets in [false, true] {
                    let spec = PrimalSpec { window, const_u, const_y, c_factor, feedthrough, targets };
                    let layout = PrimalLayout::new(&kd, &spec, usize::MAX).unwrap();
                    let block = layout.block(&kd, 10..60).unwrap();
                    assert_eq!(block.nrows(), layout.rows());
                    for j in 0..block.ncols() {
                        for row in 0..layout.rows() {
                            let (a, b) = (block[(row, j)], layout.entry(&kd, row, 10 + j));
                            assert!((a - b).abs() <= 1e-14 * a.abs().max(b.abs()).max(1e-300), "{spec:?} row {row} col {j}: {a} vs {b}");
                        }
                    }
                    checked += 1;
                }
            }
        }
    }
    assert_eq!(checked, 3 * 4 * 3 * 2);
}
