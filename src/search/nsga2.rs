//! NSGA-II (Deb, Pratap, Agarwal, Meyarivan, "A fast and elitist multiobjective genetic
//! algorithm: NSGA-II", IEEE Trans. Evol. Comput. 6(2), 2002) on the unit box [0, 1]^n, in
//! ask/tell form. The first population is uniform in the box; each later one is made from the
//! parents by binary tournaments (lower front, then larger crowding distance), simulated
//! binary crossover (SBX, bounded form of Deb's reference code, probability `crossover`, index
//! `eta_c`) and polynomial mutation (probability `mutation` per variable, index `eta_m`);
//! parents and offspring are then sorted into fronts with constrained domination
//! ([`super::pareto`]) and the next parents are the best fronts, the last one cut by crowding
//! distance. The defaults are the paper's: crossover 0.9, mutation 1/n, eta_c = eta_m = 20.

use super::pareto::{crowding_distance, non_dominated_sort, Point};
use crate::sweep::rng::Rng;

/// Variation settings.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// Population size (even; odd sizes are rounded up).
    pub population: usize,
    pub crossover: f64,
    /// Per-variable mutation probability (None: 1/n).
    pub mutation: Option<f64>,
    pub eta_c: f64,
    pub eta_m: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            population: 100,
            crossover: 0.9,
            mutation: None,
            eta_c: 20.0,
            eta_m: 20.0,
        }
    }
}

/// A member of the parent population.
#[derive(Clone, Debug, PartialEq)]
pub struct Member {
    pub x: Vec<f64>,
    pub point: Point,
    pub front: usize,
    pub crowding: f64,
}

/// The state of an NSGA-II run.
#[derive(Clone, Debug)]
pub struct Nsga2 {
    n: usize,
    settings: Settings,
    rng: Rng,
    parents: Vec<Member>,
    pending: Option<Vec<Vec<f64>>>,
    generation: u64,
}

impl Nsga2 {
    pub fn new(n: usize, mut settings: Settings, seed: u64) -> Self {
        settings.population = settings.population.max(4).div_ceil(2) * 2;
        Nsga2 {
            n,
            settings,
            rng: Rng::new(seed),
            parents: Vec::new(),
            pending: None,
            generation: 0,
        }
    }

    pub fn population(&self) -> usize {
        self.settings.population
    }

    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// The current parents (the best population so far), after at least one tell.
    pub fn parents(&self) -> &[Member] {
        &self.parents
    }

    /// The next population to evaluate, in [0, 1]^n. Asking twice without telling returns the
    /// same points.
    pub fn ask(&mut self) -> Vec<Vec<f64>> {
        if let Some(p) = &self.pending {
            return p.clone();
        }
        let size = self.settings.population;
        let n = self.n;
        let points: Vec<Vec<f64>> = if self.parents.is_empty() {
            (0..size)
                .map(|_| (0..n).map(|_| self.rng.uniform()).collect())
                .collect()
        } else {
            let mut children = Vec::with_capacity(size);
            while children.len() < size {
                let a = self.tournament();
                let b = self.tournament();
                let (mut c1, mut c2) = (self.parents[a].x.clone(), self.parents[b].x.clone());
                if self.rng.uniform() <= self.settings.crossover {
                    self.sbx(&mut c1, &mut c2);
                }
                self.mutate(&mut c1);
                self.mutate(&mut c2);
                children.push(c1);
                children.push(c2);
            }
            children
        };
        self.pending = Some(points.clone());
        points
    }

    /// Tell the objectives and violations of the population asked, in its order.
    pub fn tell(&mut self, evaluated: &[Point]) {
        let Some(xs) = self.pending.take() else {
            return;
        };
        assert_eq!(xs.len(), evaluated.len(), "one result per candidate");
        let mut pool: Vec<(Vec<f64>, Point)> = self
            .parents
            .drain(..)
            .map(|m| (m.x, m.point))
            .chain(xs.into_iter().zip(evaluated.iter().cloned()))
            .collect();
        let points: Vec<Point> = pool.iter().map(|(_, p)| p.clone()).collect();
        let fronts = non_dominated_sort(&points);
        let size = self.settings.population;
        let mut next: Vec<Member> = Vec::with_capacity(size);
        for (rank, front) in fronts.iter().enumerate() {
            let distance = crowding_distance(&points, front);
            let mut members: Vec<(usize, f64)> = front
                .iter()
                .copied()
                .zip(distance.iter().copied())
                .collect();
            if next.len() + members.len() > size {
                members.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
                members.truncate(size - next.len());
            }
            for (i, d) in members {
                next.push(Member {
                    x: std::mem::take(&mut pool[i].0),
                    point: points[i].clone(),
                    front: rank,
                    crowding: d,
                });
            }
            if next.len() >= size {
                break;
            }
        }
        self.parents = next;
        self.generation += 1;
    }

    fn tournament(&mut self) -> usize {
        let n = self.parents.len() as u64;
        let a = self.rng.below(n) as usize;
        let b = self.rng.below(n) as usize;
        let (pa, pb) = (&self.parents[a], &self.parents[b]);
        if pa.front != pb.front {
            return if pa.front < pb.front { a } else { b };
        }
        if pa.crowding != pb.crowding {
            return if pa.crowding > pb.crowding { a } else { b };
        }
        if self.rng.uniform() < 0.5 {
            a
        } else {
            b
        }
    }

    /// Simulated binary crossover on [0, 1] (Deb's bounded form).
    fn sbx(&mut self, c1: &mut [f64], c2: &mut [f64]) {
        let eta = self.settings.eta_c;
        for i in 0..self.n {
            if self.rng.uniform() > 0.5 {
                continue;
            }
            let (x1, x2) = (c1[i], c2[i]);
            if (x1 - x2).abs() <= 1e-14 {
                continue;
            }
            let (y1, y2) = (x1.min(x2), x1.max(x2));
            let (lo, hi) = (0.0, 1.0);
            let u = self.rng.uniform();
            let spread = |beta: f64| {
                let alpha = 2.0 - beta.powf(-(eta + 1.0));
                if u <= 1.0 / alpha {
                    (u * alpha).powf(1.0 / (eta + 1.0))
                } else {
                    (1.0 / (2.0 - u * alpha)).powf(1.0 / (eta + 1.0))
                }
            };
            let beta_q = spread(1.0 + 2.0 * (y1 - lo) / (y2 - y1));
            let a = (0.5 * ((y1 + y2) - beta_q * (y2 - y1))).clamp(lo, hi);
            let beta_q = spread(1.0 + 2.0 * (hi - y2) / (y2 - y1));
            let b = (0.5 * ((y1 + y2) + beta_q * (y2 - y1))).clamp(lo, hi);
            if self.rng.uniform() <= 0.5 {
                c1[i] = b;
                c2[i] = a;
            } else {
                c1[i] = a;
                c2[i] = b;
            }
        }
    }

    /// Polynomial mutation on [0, 1] (Deb's bounded form).
    fn mutate(&mut self, x: &mut [f64]) {
        let eta = self.settings.eta_m;
        let pm = self.settings.mutation.unwrap_or(1.0 / self.n.max(1) as f64);
        for v in x.iter_mut() {
            if self.rng.uniform() > pm {
                continue;
            }
            let y = *v;
            let (d1, d2) = (y, 1.0 - y);
            let u = self.rng.uniform();
            let power = 1.0 / (eta + 1.0);
            let dq = if u < 0.5 {
                let val = 2.0 * u + (1.0 - 2.0 * u) * (1.0 - d1).powf(eta + 1.0);
                val.powf(power) - 1.0
            } else {
                let val = 2.0 * (1.0 - u) + 2.0 * (u - 0.5) * (1.0 - d2).powf(eta + 1.0);
                1.0 - val.powf(power)
            };
            *v = (y + dq).clamp(0.0, 1.0);
        }
    }
}
