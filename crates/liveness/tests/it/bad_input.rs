//! Bad settings and input: typed errors naming the defect, never a panic or a hang.

use crate::common::models;
use liveness::{
    Benchmark, BoxObstacle, Domain, Error, Family, Method, Models, MAX_REDRAWS, MAX_RUNS_PER_FAMILY,
};
use nalgebra::Vector2;

fn analytic() -> Models<'static> {
    Models {
        lpvds: None,
        node: None,
        learned_domain: Domain::new(Vector2::repeat(-1.0), Vector2::repeat(1.0)).unwrap(),
    }
}

#[test]
fn bad_benchmarks_are_refused_with_the_setting_at_fault() {
    for runs in [0, MAX_RUNS_PER_FAMILY + 1] {
        assert_eq!(
            Benchmark::new(Family::Spiral, runs, 1, analytic()).unwrap_err(),
            Error::OutOfRange {
                what: "runs per family",
                value: runs,
                min: 1,
                max: MAX_RUNS_PER_FAMILY
            }
        );
    }
    for family in [Family::Lpvds, Family::Node] {
        assert_eq!(
            Benchmark::new(family, 5, 1, analytic()).unwrap_err(),
            Error::MissingModel { family }
        );
    }
    let b = Benchmark::new(Family::Spiral, 5, 1, analytic()).unwrap();
    let scene = b.scene(0).unwrap();
    assert_eq!(
        b.run_start(&scene, 10, &[Method::CbfOnH]).unwrap_err(),
        Error::NoStart {
            start: 10,
            starts: 10
        }
    );
}

#[test]
fn bad_start_boxes_are_refused() {
    let nan = Vector2::new(f64::NAN, 0.0);
    assert!(matches!(
        Domain::new(nan, Vector2::repeat(1.0)),
        Err(Error::NotFinite { .. })
    ));
    assert!(matches!(
        Domain::new(Vector2::repeat(1.0), Vector2::new(2.0, 1.0)),
        Err(Error::EmptyDomain {
            min_y: 1.0,
            max_y: 1.0,
            ..
        })
    ));
    assert!(matches!(
        Domain::new(Vector2::repeat(-1e300), Vector2::repeat(1e300)),
        Err(Error::EmptyDomain { .. })
    ));
    assert!(matches!(
        Domain::around(&[], 0.1),
        Err(Error::NotFinite { .. })
    ));
    assert!(matches!(
        Domain::around(&[Vector2::zeros()], 0.1),
        Err(Error::EmptyDomain { .. })
    ));
    assert!(matches!(
        Domain::around(&[Vector2::zeros(), Vector2::repeat(1.0)], f64::NAN),
        Err(Error::NotFinite { .. })
    ));
    assert!(matches!(
        BoxObstacle::new(Vector2::zeros(), Vector2::repeat(1.0), f64::INFINITY),
        Err(Error::NotFinite { .. })
    ));
    assert!(matches!(
        BoxObstacle::new(Vector2::zeros(), Vector2::new(1.0, -1.0), 0.0),
        Err(Error::Geometry(_))
    ));
}

/// A learned start box so small around x* that no obstacle fits clear of it: the generator gives
/// up after its redraw limit with an error naming the scene, instead of looping.
#[test]
fn a_family_that_leaves_no_room_fails_after_the_redraw_limit() {
    let mut m = models();
    m.learned_domain = Domain::new(Vector2::repeat(-1e-6), Vector2::repeat(1e-6)).unwrap();
    let b = Benchmark::new(Family::Lpvds, 5, 1, m).unwrap();
    assert_eq!(
        b.scene(3).unwrap_err(),
        Error::NoScene {
            family: Family::Lpvds,
            index: 3,
            redraws: MAX_REDRAWS,
            limit: MAX_REDRAWS
        }
    );
}
