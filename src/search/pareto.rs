//! Pareto dominance for minimisation: the fast non-dominated sort and the crowding distance of
//! NSGA-II (Deb, Pratap, Agarwal, Meyarivan, IEEE Trans. Evol. Comput. 6(2), 2002), with Deb's
//! constrained domination (a feasible point dominates every infeasible one; of two infeasible
//! points the one with the smaller violation dominates).

/// A point in objective space with its constraint violation (0: feasible).
#[derive(Clone, Debug, PartialEq)]
pub struct Point {
    pub objectives: Vec<f64>,
    pub violation: f64,
}

impl Point {
    pub fn feasible(&self) -> bool {
        self.violation == 0.0 && self.objectives.iter().all(|x| x.is_finite())
    }
}

/// Whether `a` dominates `b` (all objectives <=, one <) for minimisation.
pub fn dominates(a: &[f64], b: &[f64]) -> bool {
    let mut strictly = false;
    for (x, y) in a.iter().zip(b) {
        if x > y {
            return false;
        }
        if x < y {
            strictly = true;
        }
    }
    strictly
}

/// Constrained domination.
pub fn constrained_dominates(a: &Point, b: &Point) -> bool {
    match (a.feasible(), b.feasible()) {
        (true, true) => dominates(&a.objectives, &b.objectives),
        (true, false) => true,
        (false, true) => false,
        (false, false) => a.violation < b.violation,
    }
}

/// The fronts of the fast non-dominated sort: indices of the first (non-dominated) front, then
/// of the next, and so on; each front in index order.
pub fn non_dominated_sort(points: &[Point]) -> Vec<Vec<usize>> {
    let n = points.len();
    let mut dominated_by_me: Vec<Vec<usize>> = vec![Vec::new(); n];
    let mut count = vec![0usize; n];
    for p in 0..n {
        for q in 0..n {
            if p == q {
                continue;
            }
            if constrained_dominates(&points[p], &points[q]) {
                dominated_by_me[p].push(q);
            } else if constrained_dominates(&points[q], &points[p]) {
                count[p] += 1;
            }
        }
    }
    let mut fronts = Vec::new();
    let mut current: Vec<usize> = (0..n).filter(|&p| count[p] == 0).collect();
    while !current.is_empty() {
        let mut next = Vec::new();
        for &p in &current {
            for &q in &dominated_by_me[p] {
                count[q] -= 1;
                if count[q] == 0 {
                    next.push(q);
                }
            }
        }
        next.sort_unstable();
        fronts.push(current);
        current = next;
    }
    fronts
}

/// The crowding distance of each member of one front (`front` indexes `points`): the sum over
/// objectives of the normalised gap between its two neighbours; the extremes get +inf.
pub fn crowding_distance(points: &[Point], front: &[usize]) -> Vec<f64> {
    let m = front.len();
    let mut distance = vec![0.0; m];
    if m <= 2 {
        return vec![f64::INFINITY; m];
    }
    let k = points[front[0]].objectives.len();
    for obj in 0..k {
        let mut order: Vec<usize> = (0..m).collect();
        order.sort_by(|&a, &b| {
            points[front[a]].objectives[obj]
                .total_cmp(&points[front[b]].objectives[obj])
                .then(a.cmp(&b))
        });
        let lo = points[front[order[0]]].objectives[obj];
        let hi = points[front[order[m - 1]]].objectives[obj];
        distance[order[0]] = f64::INFINITY;
        distance[order[m - 1]] = f64::INFINITY;
        let span = hi - lo;
        if !(span > 0.0 && span.is_finite()) {
            continue;
        }
        for w in 1..m - 1 {
            let next = points[front[order[w + 1]]].objectives[obj];
            let prev = points[front[order[w - 1]]].objectives[obj];
            distance[order[w]] += (next - prev) / span;
        }
    }
    distance
}

/// Which of `points` (all treated as feasible, minimisation in every coordinate) are
/// Pareto-efficient: not dominated by any other. Points with a non-finite coordinate are never
/// efficient. O(n log n) for two objectives, O(n^2) otherwise.
pub fn efficient(points: &[Vec<f64>]) -> Vec<bool> {
    let n = points.len();
    let finite: Vec<bool> = points
        .iter()
        .map(|p| p.iter().all(|x| x.is_finite()))
        .collect();
    let mut out = vec![false; n];
    if points.first().is_some_and(|p| p.len() == 2) {
        // Sweep by the first objective (ties by the second): a point is efficient when its
        // second objective is below every one seen before it, or equal to the previous
        // efficient point's duplicate.
        let mut order: Vec<usize> = (0..n).filter(|&i| finite[i]).collect();
        order.sort_by(|&a, &b| {
            points[a][0]
                .total_cmp(&points[b][0])
                .then(points[a][1].total_cmp(&points[b][1]))
        });
        let mut best_second = f64::INFINITY;
        let mut last: Option<usize> = None;
        for &i in &order {
            let p = &points[i];
            if p[1] < best_second {
                best_second = p[1];
                out[i] = true;
                last = Some(i);
            } else if last.is_some_and(|l| points[l] == *p) {
                out[i] = true; // a duplicate of an efficient point is not dominated
            }
        }
        return out;
    }
    for i in 0..n {
        if !finite[i] {
            continue;
        }
        out[i] = !(0..n).any(|j| j != i && finite[j] && dominates(&points[j], &points[i]));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(a: f64, b: f64) -> Point {
        Point {
            objectives: vec![a, b],
            violation: 0.0,
        }
    }

    #[test]
    fn fronts_of_a_small_set() {
        let pts = vec![
            p(1.0, 5.0),
            p(2.0, 2.0),
            p(3.0, 3.0),
            p(5.0, 1.0),
            p(4.0, 4.0),
        ];
        let fronts = non_dominated_sort(&pts);
        assert_eq!(fronts, vec![vec![0, 1, 3], vec![2], vec![4]]);
        let d = crowding_distance(&pts, &fronts[0]);
        assert!(d[0].is_infinite() && d[2].is_infinite());
        // The middle point: (5 - 1)/4 in the first objective + (5 - 1)/4 in the second.
        assert!((d[1] - 2.0).abs() < 1e-15);
    }

    #[test]
    fn infeasible_points_come_after_feasible_ones() {
        let mut bad = p(0.0, 0.0);
        bad.violation = 0.5;
        let mut worse = p(0.0, 0.0);
        worse.violation = 1.0;
        let fronts = non_dominated_sort(&[worse, p(9.0, 9.0), bad]);
        assert_eq!(fronts, vec![vec![1], vec![2], vec![0]]);
    }

    #[test]
    fn efficient_matches_the_quadratic_definition() {
        let mut rng = crate::sweep::rng::Rng::new(3);
        for dims in [2, 3] {
            let pts: Vec<Vec<f64>> = (0..300)
                .map(|_| (0..dims).map(|_| (rng.uniform() * 20.0).floor()).collect())
                .collect();
            let fast = efficient(&pts);
            for (i, e) in fast.iter().enumerate() {
                let dominated = pts.iter().any(|q| dominates(q, &pts[i]));
                assert_eq!(*e, !dominated, "point {i} {:?}", pts[i]);
            }
            assert!(fast.iter().any(|&e| e));
        }
        assert_eq!(
            efficient(&[vec![f64::NAN, 0.0], vec![1.0, 1.0]]),
            [false, true]
        );
    }
}
