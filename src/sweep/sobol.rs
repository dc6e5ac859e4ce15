//! Sobol low-discrepancy points (Joe and Kuo's direction numbers, new-joe-kuo-6.21201), with a
//! random digital shift per dimension from the sweep seed. A digital shift keeps the net
//! property: the first 2^m points put exactly one point in each of the 2^m equal intervals of
//! every dimension.

/// (s, a, m_1..m_s) of dimensions 2, 3, ... (dimension 1 is the van der Corput sequence).
const DIRECTIONS: &[(u32, u32, &[u32])] = &[
    (1, 0, &[1]),
    (2, 1, &[1, 3]),
    (3, 1, &[1, 3, 1]),
    (3, 2, &[1, 1, 1]),
    (4, 1, &[1, 1, 3, 3]),
    (4, 4, &[1, 3, 5, 13]),
    (5, 2, &[1, 1, 5, 5, 17]),
    (5, 4, &[1, 1, 5, 5, 5]),
    (5, 7, &[1, 1, 7, 11, 19]),
    (5, 11, &[1, 1, 5, 1, 1]),
    (5, 13, &[1, 1, 1, 3, 11]),
    (5, 14, &[1, 3, 5, 5, 31]),
    (6, 1, &[1, 3, 3, 9, 7, 49]),
    (6, 13, &[1, 1, 1, 15, 21, 21]),
    (6, 16, &[1, 3, 1, 13, 27, 49]),
];

/// Largest number of Sobol dimensions supported.
pub const MAX_DIMENSIONS: usize = DIRECTIONS.len() + 1;

/// A Sobol sequence in `dims` dimensions.
pub struct Sobol {
    directions: Vec<[u32; 32]>,
    shifts: Vec<u32>,
}

impl Sobol {
    /// `shifts[d]` is XORed into dimension d (all zero: the plain sequence).
    pub fn new(dims: usize, shifts: Vec<u32>) -> Self {
        assert!(
            dims <= MAX_DIMENSIONS,
            "at most {MAX_DIMENSIONS} Sobol dimensions"
        );
        assert_eq!(shifts.len(), dims);
        let mut directions = Vec::with_capacity(dims);
        for d in 0..dims {
            let mut v = [0u32; 32];
            if d == 0 {
                for (k, value) in v.iter_mut().enumerate() {
                    *value = 1 << (31 - k);
                }
            } else {
                let (s, a, m) = DIRECTIONS[d - 1];
                let s = s as usize;
                for k in 0..32 {
                    v[k] = if k < s {
                        m[k] << (31 - k)
                    } else {
                        let mut x = v[k - s] ^ (v[k - s] >> s);
                        for j in 1..s {
                            if (a >> (s - 1 - j)) & 1 == 1 {
                                x ^= v[k - j];
                            }
                        }
                        x
                    };
                }
            }
            directions.push(v);
        }
        Sobol { directions, shifts }
    }

    /// Coordinate `d` of point `index` (Gray-code order), in [0, 1).
    pub fn point(&self, index: u64, d: usize) -> f64 {
        let gray = index ^ (index >> 1);
        let mut x = 0u32;
        for k in 0..32 {
            if (gray >> k) & 1 == 1 {
                x ^= self.directions[d][k];
            }
        }
        (x ^ self.shifts[d]) as f64 / 4_294_967_296.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_points_of_the_plain_sequence() {
        let s = Sobol::new(2, vec![0, 0]);
        let pts: Vec<(f64, f64)> = (0..4).map(|i| (s.point(i, 0), s.point(i, 1))).collect();
        assert_eq!(pts, [(0.0, 0.0), (0.5, 0.5), (0.75, 0.25), (0.25, 0.75)]);
    }

    #[test]
    fn every_dimension_is_balanced_and_pairs_are_nets() {
        let dims = MAX_DIMENSIONS;
        let shifts: Vec<u32> = (0..dims as u32)
            .map(|d| d.wrapping_mul(0x9E37_79B9))
            .collect();
        let s = Sobol::new(dims, shifts);
        let n = 1024u64;
        for d in 0..dims {
            let mut hits = vec![0; n as usize];
            for i in 0..n {
                hits[(s.point(i, d) * n as f64) as usize] += 1;
            }
            assert!(
                hits.iter().all(|&h| h == 1),
                "dimension {d} is not stratified"
            );
        }
        // Dimensions 1 and 2 form a (0, m, 2)-net: one point per 32 x 32 box.
        let mut boxes = vec![0; 1024];
        for i in 0..n {
            let (x, y) = (
                (s.point(i, 0) * 32.0) as usize,
                (s.point(i, 1) * 32.0) as usize,
            );
            boxes[y * 32 + x] += 1;
        }
        assert!(boxes.iter().all(|&b| b == 1));
    }
}
