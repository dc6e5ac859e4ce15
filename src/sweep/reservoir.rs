//! A uniform sample of a stream of values (reservoir sampling): the medians and quantiles of
//! the merge's summary and of the heatmaps' cells, which both stream over the chunk files.

use super::rng::Rng;

/// A uniform sample of a stream of values, of at most `cap` values.
#[derive(Clone, Debug)]
pub struct Reservoir {
    cap: usize,
    seen: u64,
    values: Vec<f64>,
    rng: Rng,
}

impl Reservoir {
    pub fn new(cap: usize) -> Self {
        Reservoir {
            cap,
            seen: 0,
            values: Vec::new(),
            rng: Rng::new(0x5EED),
        }
    }

    pub fn push(&mut self, x: f64) {
        self.seen += 1;
        if self.values.len() < self.cap {
            self.values.push(x);
        } else {
            let j = self.rng.below(self.seen) as usize;
            if j < self.cap {
                self.values[j] = x;
            }
        }
    }

    /// The q-quantile (0..1) of the sample, linear interpolation; NaN when empty.
    pub fn quantile(&self, q: f64) -> f64 {
        if self.values.is_empty() {
            return f64::NAN;
        }
        let mut v = self.values.clone();
        v.sort_by(f64::total_cmp);
        let pos = q * (v.len() - 1) as f64;
        let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
        v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
    }

    pub fn is_exact(&self) -> bool {
        self.seen as usize <= self.cap
    }
}
