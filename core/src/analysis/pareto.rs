//! The Pareto front of a sweep (Remark 2): points of (updates, error), both to be
//! minimized, that no other point beats in one without losing in the other.

use std::cmp::Ordering;

/// Which of `points` (x, y) are Pareto-optimal when both coordinates are minimized: a
/// point is dominated if another is at least as small in both and smaller in one. Equal
/// points do not dominate each other, so copies of an optimal point are all optimal.
/// O(n log n); coordinates must not be NaN.
pub fn pareto_optimal(points: &[(f64, f64)]) -> Vec<bool> {
    let mut order: Vec<usize> = (0..points.len()).collect();
    order.sort_by(|&a, &b| by_xy(points[a], points[b]));
    let mut optimal = vec![false; points.len()];
    // The smallest y among points of strictly smaller x.
    let mut best_before = f64::INFINITY;
    let mut i = 0;
    while i < order.len() {
        let x = points[order[i]].0;
        let group_end = order[i..].iter().position(|&j| points[j].0 != x).map_or(order.len(), |n| i + n);
        // Sorted by y inside the group: its first point has the group's smallest y.
        let y_min = points[order[i]].1;
        if y_min < best_before {
            for &j in order[i..group_end].iter().take_while(|&&j| points[j].1 == y_min) {
                optimal[j] = true;
            }
        }
        best_before = best_before.min(y_min);
        i = group_end;
    }
    optimal
}

fn by_xy(a: (f64, f64), b: (f64, f64)) -> Ordering {
    a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1))
}

/// The point with the smallest x among those with y ≤ `max_y` (ties: smaller y, then
/// the earlier point), or `None` if no point is within the bound.
pub fn best_under(points: &[(f64, f64)], max_y: f64) -> Option<usize> {
    (0..points.len())
        .filter(|&i| points[i].1 <= max_y)
        .min_by(|&a, &b| by_xy(points[a], points[b]).then(a.cmp(&b)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The definition, point against point.
    fn brute_force(points: &[(f64, f64)]) -> Vec<bool> {
        points
            .iter()
            .map(|p| !points.iter().any(|q| q.0 <= p.0 && q.1 <= p.1 && (q.0 < p.0 || q.1 < p.1)))
            .collect()
    }

    #[test]
    fn a_hand_made_front() {
        // Updates against d_RMS. By hand: A (10, 0.9), C (20, 0.5) and E (60, 0.2) are the
        // front; B (15, 0.95) loses to A in both; D (40, 0.5) ties C's error with more
        // updates; F (60, 0.3) ties E's updates with more error; G (80, 0.2) ties E's error
        // with more updates; H equals C exactly and is kept with it.
        let p = [
            (10.0, 0.9),
            (15.0, 0.95),
            (20.0, 0.5),
            (40.0, 0.5),
            (60.0, 0.2),
            (60.0, 0.3),
            (80.0, 0.2),
            (20.0, 0.5),
        ];
        assert_eq!(pareto_optimal(&p), [true, false, true, false, true, false, false, true]);
        assert_eq!(pareto_optimal(&[]), Vec::<bool>::new());
        assert_eq!(pareto_optimal(&[(1.0, 1.0)]), [true]);
    }

    #[test]
    fn the_best_point_under_a_bound() {
        let p = [(10.0, 0.9), (20.0, 0.5), (60.0, 0.2), (20.0, 0.4)];
        // Under 0.5: (20, 0.5) and (20, 0.4) tie on updates; the smaller error wins.
        assert_eq!(best_under(&p, 0.5), Some(3));
        assert_eq!(best_under(&p, 1.0), Some(0));
        assert_eq!(best_under(&p, 0.2), Some(2));
        assert_eq!(best_under(&p, 0.1), None);
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, rng_algorithm: proptest::test_runner::RngAlgorithm::ChaCha, rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed_f0e1), ..ProptestConfig::default() })]
        #[test]
        fn matches_the_definition(raw in proptest::collection::vec((0u8..6, 0u8..6), 0..40)) {
            // Small integer grids make ties frequent.
            let points: Vec<(f64, f64)> = raw.iter().map(|&(x, y)| (f64::from(x), f64::from(y))).collect();
            prop_assert_eq!(pareto_optimal(&points), brute_force(&points));
        }
    }
}
