//! The nalgebra interop (feature `nalgebra`): a data set built from
//! `DMatrix` identifies to the same model as the same numbers in faer, and
//! a model's matrices come back as exact copies.
#![cfg(feature = "nalgebra")]

use lpvsid::cases::Verdult;
use lpvsid::data::to_nalgebra;
use lpvsid::identify::{identify, LpvParams, Order};
use lpvsid::Dataset;

#[test]
fn dmatrix_data_identify_to_the_same_model() {
    let d = Verdult::builtin().generate(500, Some(40.0), 3).unwrap().train;
    let (u, y, mu) = (to_nalgebra(d.u()), to_nalgebra(d.y()), to_nalgebra(d.mu()));
    assert_eq!((u.nrows(), u.ncols()), (2, 500));
    let back = Dataset::from_nalgebra(&u, &y, Some(&mu)).unwrap();
    let params = LpvParams::opt(3, 3).order(Order::Fixed(4));
    let a = identify(&d, &params).unwrap().model;
    let b = identify(&back, &params).unwrap().model;
    assert_eq!(a.to_json(), b.to_json());
    let parts = a.to_nalgebra();
    assert_eq!(parts.a.len(), 4);
    for (x, m) in parts.a.iter().zip(a.a()) {
        assert!((0..4).all(|i| (0..4).all(|j| x[(i, j)] == m[(i, j)])));
    }
    // Dataset::new's checks apply: a NaN is refused.
    let mut bad = y.clone();
    bad[(1, 7)] = f64::NAN;
    assert!(Dataset::from_nalgebra(&u, &bad, Some(&mu)).is_err());
}
