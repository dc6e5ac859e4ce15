//! Counter-based random numbers for the sensor models: every noise sample is a
//! pure function of (instance seed, channel, control-update index), so an instance draws the
//! same noise on every path and reruns identically anywhere. Philox4x32-10 (J. K. Salmon,
//! M. A. Moraes, R. O. Dror, D. E. Shaw, "Parallel random numbers: as easy as 1, 2, 3", SC 2011);
//! the GPU kernel has the same generator and keying (shaders/noise.wgsl), and a test shows their
//! u32 streams bit-identical.
//!
//! Keying: key = (seed lo, seed hi), counter = (index lo, index hi, channel, block); a stream
//! yields the four words of block 0, then of block 1, and so on. Uniforms lie in (0, 1), from one
//! word each: (u + 1/2) 2^-32 here in f64 (the GPU's f32 ones use the word's top 24 bits);
//! normals come by Box-Muller from two consecutive words.

const M0: u32 = 0xD251_1F53;
const M1: u32 = 0xCD9E_8D57;
const W0: u32 = 0x9E37_79B9;
const W1: u32 = 0xBB67_AE85;

/// The Philox4x32-10 block of `counter` under `key`.
pub fn philox4x32_10(counter: [u32; 4], key: [u32; 2]) -> [u32; 4] {
    let mut c = counter;
    let mut k = key;
    for round in 0..10 {
        if round > 0 {
            k = [k[0].wrapping_add(W0), k[1].wrapping_add(W1)];
        }
        let p0 = M0 as u64 * c[0] as u64;
        let p1 = M1 as u64 * c[2] as u64;
        c = [
            (p1 >> 32) as u32 ^ c[1] ^ k[0],
            p1 as u32,
            (p0 >> 32) as u32 ^ c[3] ^ k[1],
            p0 as u32,
        ];
    }
    c
}

/// The noise words of one (instance seed, channel, control-update index).
#[derive(Clone, Debug)]
pub struct NoiseStream {
    key: [u32; 2],
    counter: [u32; 4],
    block: [u32; 4],
    used: usize,
}

impl NoiseStream {
    pub fn new(seed: u64, channel: u32, index: u64) -> Self {
        NoiseStream {
            key: [seed as u32, (seed >> 32) as u32],
            counter: [index as u32, (index >> 32) as u32, channel, 0],
            block: [0; 4],
            used: 4,
        }
    }

    /// The next word of the stream.
    pub fn next_u32(&mut self) -> u32 {
        if self.used == 4 {
            self.block = philox4x32_10(self.counter, self.key);
            self.counter[3] = self.counter[3].wrapping_add(1);
            self.used = 0;
        }
        self.used += 1;
        self.block[self.used - 1]
    }

    /// A uniform in (0, 1) from the next word.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u32() as f64 + 0.5) * (1.0 / 4_294_967_296.0)
    }

    /// Two standard normals (Box-Muller) from the next two words.
    pub fn normal_pair(&mut self) -> (f64, f64) {
        let u1 = self.uniform();
        let u2 = self.uniform();
        let radius = (-2.0 * u1.ln()).sqrt();
        let angle = std::f64::consts::TAU * u2;
        (radius * angle.cos(), radius * angle.sin())
    }

    /// A standard normal: the first of [`NoiseStream::normal_pair`] (two words).
    pub fn normal(&mut self) -> f64 {
        self.normal_pair().0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Philox4x32-10 known-answer vectors of Random123's `tests/kat_vectors` (D. E. Shaw
    /// Research, github.com/DEShawResearch/random123): counter words, key words, output words.
    const KAT: [([u32; 4], [u32; 2], [u32; 4]); 3] = [
        (
            [0, 0, 0, 0],
            [0, 0],
            [0x6627e8d5, 0xe169c58d, 0xbc57ac4c, 0x9b00dbd8],
        ),
        (
            [0xffffffff; 4],
            [0xffffffff; 2],
            [0x408f276d, 0x41c83b0e, 0xa20bc7c6, 0x6d5451fd],
        ),
        (
            [0x243f6a88, 0x85a308d3, 0x13198a2e, 0x03707344],
            [0xa4093822, 0x299f31d0],
            [0xd16cfe09, 0x94fdcceb, 0x5001e420, 0x24126ea1],
        ),
    ];

    #[test]
    fn philox_reproduces_the_published_known_answers() {
        for (counter, key, expected) in KAT {
            assert_eq!(
                philox4x32_10(counter, key),
                expected,
                "{counter:x?} {key:x?}"
            );
        }
    }

    #[test]
    fn streams_are_keyed_by_seed_channel_and_index() {
        let words = |seed, channel, index| {
            let mut s = NoiseStream::new(seed, channel, index);
            (0..8).map(|_| s.next_u32()).collect::<Vec<_>>()
        };
        let base = words(7, 1, 3);
        assert_eq!(base, words(7, 1, 3));
        assert_ne!(base, words(8, 1, 3));
        assert_ne!(base, words(7, 2, 3));
        assert_ne!(base, words(7, 1, 4));
        assert_ne!(
            base,
            words(7 | 1 << 40, 1, 3),
            "the seed's high word counts"
        );
        assert_ne!(
            base,
            words(7, 1, 3 | 1 << 40),
            "the index's high word counts"
        );
        // Block 0 then block 1 of the same counter.
        let key = [7, 0];
        let b0 = philox4x32_10([3, 0, 1, 0], key);
        let b1 = philox4x32_10([3, 0, 1, 1], key);
        assert_eq!(base, [b0, b1].concat());
    }

    #[test]
    fn uniforms_and_normals_have_their_moments() {
        // 200,000 normals: mean within 5 sigma/sqrt(n), variance within 5 of its standard error.
        let n = 100_000;
        let (mut sum, mut sum2, mut umin, mut umax) = (0.0, 0.0, 1.0f64, 0.0f64);
        for index in 0..n {
            let mut s = NoiseStream::new(42, 0, index);
            let (a, b) = s.normal_pair();
            sum += a + b;
            sum2 += a * a + b * b;
            let u = NoiseStream::new(42, 1, index).uniform();
            umin = umin.min(u);
            umax = umax.max(u);
        }
        let m = 2.0 * n as f64;
        let mean = sum / m;
        let var = sum2 / m - mean * mean;
        assert!(mean.abs() < 5.0 / m.sqrt(), "mean {mean}");
        assert!((var - 1.0).abs() < 5.0 * (2.0 / m).sqrt(), "variance {var}");
        assert!(umin > 0.0 && umax < 1.0);
    }
}
