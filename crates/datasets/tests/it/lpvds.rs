//! The lpvds model JSON: the layout read from the declared sizes (K x M `Mu`, also when K = M),
//! flat and nested arrays alike, and a typed error whenever the declared sizes and the arrays
//! disagree.

use datasets::{load_lpvds_json, parse_lpvds_json, Error, LpvdsModel};
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use proptest::prelude::*;

const TWO: &str = r#"{"K": 2, "M": 2, "Prior": [0.3, 0.7],
    "Mu": [[-0.05, 0.02], [0.03, -0.01]],
    "Sigma": [[[4e-4, 1e-4], [1e-4, 3e-4]], [[2e-4, 0.0], [0.0, 5e-4]]],
    "A": [[[-1.0, 2.0], [-2.0, -1.0]], [[-2.0, 0.5], [0.0, -1.0]]],
    "attractor": [0.0, 0.0]}"#;

fn parse2(text: &str) -> Result<LpvdsModel<2>, Error> {
    parse_lpvds_json::<2>(text, "model.json")
}

#[test]
fn mu_is_read_as_k_rows_of_m_even_when_k_equals_m() {
    // K = M = 2: the nesting alone would not say whether a row is a component or a coordinate;
    // the declared sizes do (the package writes "M": Mu.shape[1]).
    let m = parse2(TWO).unwrap();
    assert_eq!(
        m.means,
        vec![Vector2::new(-0.05, 0.02), Vector2::new(0.03, -0.01)]
    );
    assert_eq!(m.priors, vec![0.3, 0.7]);
    assert_eq!(m.covariances[0], Matrix2::new(4e-4, 1e-4, 1e-4, 3e-4));
    assert_eq!(m.matrices[1], Matrix2::new(-2.0, 0.5, 0.0, -1.0));
    assert_eq!(m.attractor, Vector2::zeros());
    assert_eq!(m.lyapunov_matrix, None);
    // Flat arrays (the package's ravel()) give the same model.
    let flat = r#"{"K": 2, "M": 2, "Priors": [0.3, 0.7], "Mu": [-0.05, 0.02, 0.03, -0.01],
        "Sigma": [4e-4, 1e-4, 1e-4, 3e-4, 2e-4, 0.0, 0.0, 5e-4],
        "A": [-1.0, 2.0, -2.0, -1.0, -2.0, 0.5, 0.0, -1.0], "x_att": [0.0, 0.0]}"#;
    assert_eq!(parse2(flat).unwrap(), m);
    // P is read when present.
    let with_p = TWO.replace(
        "\"attractor\"",
        "\"P\": [[2.0, 0.5], [0.5, 1.0]], \"attractor\"",
    );
    assert_eq!(
        parse2(&with_p).unwrap().lyapunov_matrix,
        Some(Matrix2::new(2.0, 0.5, 0.5, 1.0))
    );
}

#[test]
fn a_3d_model_is_read_in_the_declared_layout() {
    // K = M = 3, flat: Mu's row c is component c.
    let text = r#"{"K": 3, "M": 3, "Prior": [0.2, 0.3, 0.5],
        "Mu": [1, 2, 3, 4, 5, 6, 7, 8, 9],
        "Sigma": [1,0,0,0,1,0,0,0,1, 2,0,0,0,2,0,0,0,2, 3,0,0,0,3,0,0,0,3],
        "A": [[[-1,0,0],[0,-1,0],[0,0,-1]], [[-2,1,0],[0,-2,0],[0,0,-2]], [[-3,0,0],[0,-3,0],[0,1,-3]]],
        "attractor": [0.1, 0.2, 0.3]}"#;
    let m = parse_lpvds_json::<3>(text, "m.json").unwrap();
    assert_eq!(m.means[1], Vector3::new(4.0, 5.0, 6.0));
    assert_eq!(m.covariances[2], 3.0 * Matrix3::identity());
    assert_eq!(m.matrices[1][(0, 1)], 1.0);
    assert_eq!(m.matrices[2][(2, 1)], 1.0);
    assert_eq!(m.attractor, Vector3::new(0.1, 0.2, 0.3));
}

#[test]
fn declared_sizes_that_disagree_with_the_arrays_are_typed_errors() {
    // Mu as M x K (a column per component) where K x M is declared.
    let three = r#"{"K": 3, "M": 2, "Prior": [0.2, 0.3, 0.5], "Mu": [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]],
        "Sigma": [[[1.0, 0.0], [0.0, 1.0]], [[1.0, 0.0], [0.0, 1.0]], [[1.0, 0.0], [0.0, 1.0]]],
        "A": [[[-1.0, 0.0], [0.0, -1.0]], [[-1.0, 0.0], [0.0, -1.0]], [[-1.0, 0.0], [0.0, -1.0]]],
        "attractor": [0.0, 0.0]}"#;
    match parse2(three) {
        Err(Error::ShapeMismatch {
            field,
            declared,
            found,
            ..
        }) => {
            assert_eq!((field, declared, found), ("Mu", vec![3, 2], vec![2, 3]));
        }
        other => panic!("{other:?}"),
    }
    let message = parse2(three).unwrap_err().to_string();
    assert!(message.contains("Mu") && message.contains("[2, 3]") && !message.contains('\n'));
    // One prior too many, a flat Sigma one short, a ragged A, a 3-D attractor.
    for (name, text, culprit) in [
        (
            "priors",
            TWO.replace("[0.3, 0.7]", "[0.3, 0.3, 0.4]"),
            "Prior",
        ),
        (
            "sigma",
            TWO.replace(
                "[[[4e-4, 1e-4], [1e-4, 3e-4]], [[2e-4, 0.0], [0.0, 5e-4]]]",
                "[4e-4, 1e-4, 1e-4, 3e-4, 2e-4, 0.0, 0.0]",
            ),
            "Sigma",
        ),
        (
            "attractor",
            TWO.replace(
                "\"attractor\": [0.0, 0.0]",
                "\"attractor\": [0.0, 0.0, 0.0]",
            ),
            "attractor",
        ),
    ] {
        match parse2(&text) {
            Err(Error::ShapeMismatch { field, .. }) => assert_eq!(field, culprit, "{name}"),
            other => panic!("{name}: {other:?}"),
        }
    }
    let ragged = TWO.replace("[[-2.0, 0.5], [0.0, -1.0]]", "[[-2.0, 0.5], [0.0]]");
    assert!(matches!(parse2(&ragged), Err(Error::Corrupt { .. })));
    // A declared dimension other than the one asked for.
    assert!(matches!(
        parse_lpvds_json::<3>(TWO, "model.json"),
        Err(Error::DimensionMismatch {
            declared: 2,
            expected: 3,
            ..
        })
    ));
}

#[test]
fn malformed_model_files_are_corrupt_with_a_reason() {
    for (name, text) in [
        ("not JSON", "{"),
        ("missing K", r#"{"M": 2}"#),
        ("K not a size", &TWO.replace("\"K\": 2", "\"K\": -2")),
        (
            "K = 0",
            r#"{"K": 0, "M": 2, "Prior": [], "Mu": [], "Sigma": [], "A": [], "attractor": [0.0, 0.0]}"#,
        ),
        (
            "a number beyond f64",
            r#"{"K": 1, "M": 2, "Prior": [1e400]}"#,
        ),
        ("a string", &TWO.replace("0.3, 0.7", "0.3, \"0.7\"")),
        ("missing A", &TWO.replace("\"A\"", "\"B\"")),
    ] {
        match parse2(text) {
            Err(Error::Corrupt { reason, .. }) => assert!(!reason.contains('\n'), "{name}"),
            other => panic!("{name}: {other:?}"),
        }
    }
    // K beyond any length is a shape error before anything is allocated.
    let huge = TWO.replace("\"K\": 2", "\"K\": 1000000000000000000");
    assert!(matches!(
        parse2(&huge),
        Err(Error::ShapeMismatch { field: "Prior", .. })
    ));
    // A missing file is an I/O error naming it.
    let missing = std::path::Path::new("/nonexistent/model.json");
    assert!(matches!(
        load_lpvds_json::<2>(missing),
        Err(Error::Io { .. })
    ));
}

proptest! {
    /// Arbitrary sizes and numbers: a model whose sizes are the declared ones, or a typed error.
    #[test]
    fn the_reader_never_panics(k in 0u64..4, m in 1u64..4, prior in -1e3..1e3f64, cut in 0usize..200) {
        let text = format!(
            r#"{{"K": {k}, "M": {m}, "Prior": [{prior}], "Mu": [[{prior}, 0.0]], "Sigma": [[[1.0, 0.0], [0.0, 1.0]]],
                "A": [[[-1.0, 0.0], [0.0, -1.0]]], "attractor": [0.0, 0.0]}}"#
        );
        let text = &text[..cut.min(text.len())];
        if let Ok(model) = parse2(text) {
            prop_assert_eq!(model.priors.len() as u64, k);
        }
        if let Ok(model) = parse_lpvds_json::<3>(text, "m.json") {
            prop_assert_eq!(model.means.len() as u64, k);
        }
    }
}
