//! The exact small QP against Clarabel on random problems, and Clarabel's allocations.

use crate::alloc::allocations;
use nalgebra::Vector2;
use rand::{rngs::SmallRng, Rng, SeedableRng};
use safety_qp::{solve_small, ClarabelQp, Constraint, Error};

fn random_rows(rng: &mut SmallRng, m: usize, slack: bool) -> Vec<Constraint<2>> {
    (0..m)
        .map(|i| Constraint {
            normal: Vector2::new(rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)),
            slack: if slack && i == 1 { 1.0 } else { 0.0 },
            bound: rng.random_range(-1.0..2.0),
        })
        .collect()
}

#[test]
fn exact_small_qp_equals_clarabel() {
    let mut rng = SmallRng::seed_from_u64(51);
    let (mut agreed, mut infeasible) = (0, 0);
    for m in 1..=4 {
        for slack in [false, true] {
            let weight = slack.then_some(3.0);
            let mut solver = ClarabelQp::<2>::new(m, weight).unwrap();
            for _ in 0..200 {
                let rows = random_rows(&mut rng, m, slack);
                let exact = solve_small(&rows, weight);
                let reference = solver.solve(&rows).unwrap();
                match (exact, reference) {
                    (Some(a), Some(b)) => {
                        assert!(
                            (a.correction - b.correction).norm() < 1e-6,
                            "{rows:?}: {a:?} vs {b:?}"
                        );
                        assert!((a.slack - b.slack).abs() < 1e-6);
                        agreed += 1;
                    }
                    (None, None) => infeasible += 1,
                    (a, b) => panic!("feasibility disagrees on {rows:?}: {a:?} vs {b:?}"),
                }
            }
        }
    }
    assert!(
        agreed > 1000 && infeasible > 10,
        "{agreed} agreed, {infeasible} infeasible"
    );
}

#[test]
fn clarabel_allocations_per_solve_are_measured() {
    let mut solver = ClarabelQp::<2>::new(3, Some(3.0)).unwrap();
    let mut rng = SmallRng::seed_from_u64(52);
    let rows = random_rows(&mut rng, 3, true);
    solver.solve(&rows).unwrap(); // warm
    let (_, count) = allocations(|| solver.solve(&rows).unwrap());
    println!("Clarabel: {count} allocations per solve (3 rows, slack)");
    // Recorded in docs/benchmarks.md; the exact small-QP path allocates none.
    let (_, exact) = allocations(|| solve_small(&rows, Some(3.0)));
    assert_eq!(exact, 0);
    assert!(count < 1000);
}

#[test]
fn clarabel_set_up_rejects_bad_input() {
    assert!(matches!(
        ClarabelQp::<2>::new(0, None),
        Err(Error::RowCount { found: 0, .. })
    ));
    // A huge row count is refused before anything is allocated.
    for rows in [safety_qp::MAX_CLARABEL_ROWS + 1, 1 << 33, usize::MAX] {
        assert!(matches!(
            ClarabelQp::<2>::new(rows, None),
            Err(Error::RowCount { found, .. }) if found == rows
        ));
    }
    assert!(matches!(
        ClarabelQp::<2>::new(2, Some(0.0)),
        Err(Error::NotPositive { .. })
    ));
    assert!(matches!(
        ClarabelQp::<2>::new(2, Some(f64::NAN)),
        Err(Error::NotFinite { .. })
    ));
    let mut s = ClarabelQp::<2>::new(2, None).unwrap();
    assert!(matches!(
        s.solve(&[]),
        Err(Error::RowCount {
            expected: 2,
            found: 0,
            ..
        })
    ));
    assert!(solve_small(
        &[Constraint {
            normal: Vector2::x(),
            slack: 0.0,
            bound: 0.0
        }; 5],
        None
    )
    .is_none());
}
