//! Counter-based random numbers for the sensor models: every noise sample is a
//! pure function of (instance seed, channel, control-update index), so an instance draws the
//! same noise on every path and reruns identically anywhere. Philox4x32-10 (J. K. Salmon,
//! M. A. Moraes, R. O. Dror, D. E. Shaw, "Parallel random numbers: as easy as 1, 2, 3", SC 2011);
//! the GPU kernel has the same generator and keying (shaders/noise.wgsl), and a test shows their
//! u32 streams bit-identical.
//!
//! Keying: key = (seed lo, seed hi), counter = (index lo, index hi, stream, block); a stream
//! yields the four words of block 0, then of block 1, and so on. Uniforms lie in (0, 1), from one
//! word each: (u + 1/2) 2^-32 here in f64 (the GPU's f32 ones use the word's top 24 bits);
//! normals come by Box-Muller from two consecutive words.
//!
//! The sensors' channels are drawn four at a time: channels 4g .. 4g + 3 are the four normals
//! of block 0 of stream g (words 0 and 1 give the cosine and sine normals of channels 4g and
//! 4g + 1, words 2 and 3 those of 4g + 2 and 4g + 3), so one Philox block, one logarithm and one
//! sine-cosine pair serve two channels. [`group_normals`] computes them for every lane at once,
//! with the logarithm and the sine and cosine written over [`Real`]'s exact operations, so
//! every lane width gives the bits of the `f64` path.

use crate::real::{math, Real};
use crate::sim::integrator::MAX_LANES;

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

/// Channels per noise group: the four normals of one Philox block.
pub const GROUP_CHANNELS: u32 = 4;

/// Philox4x32-10 on the lanes `0..lanes` at once: `counter[w][i]` is word w of lane i's counter,
/// `key[w][i]` word w of its key. The same rounds as [`philox4x32_10`], written lane by lane so
/// that the compiler turns each into vector instructions (32 x 32 -> 64-bit products).
#[inline(always)]
pub fn philox4x32_10_lanes(
    counter: [[u32; MAX_LANES]; 4],
    key: [[u32; MAX_LANES]; 2],
    lanes: usize,
) -> [[u32; MAX_LANES]; 4] {
    let [mut c0, mut c1, mut c2, mut c3] = counter;
    let [mut k0, mut k1] = key;
    for round in 0..10 {
        if round > 0 {
            for i in 0..lanes {
                k0[i] = k0[i].wrapping_add(W0);
                k1[i] = k1[i].wrapping_add(W1);
            }
        }
        for i in 0..lanes {
            let p0 = M0 as u64 * c0[i] as u64;
            let p1 = M1 as u64 * c2[i] as u64;
            let (n0, n2) = (
                (p1 >> 32) as u32 ^ c1[i] ^ k0[i],
                (p0 >> 32) as u32 ^ c3[i] ^ k1[i],
            );
            c0[i] = n0;
            c1[i] = p1 as u32;
            c2[i] = n2;
            c3[i] = p0 as u32;
        }
    }
    [c0, c1, c2, c3]
}

/// ln of the uniform (w + 1/2) 2^-32 of each lane's word `w`, within one ulp (see
/// [`math::ln_scaled`]). The exponent is read off the integer 2w + 1, whose value times 2^-33
/// is the uniform, so no bits of a float need splitting.
#[inline(always)]
pub fn ln_uniform<S: Real>(words: &[u32; MAX_LANES]) -> S {
    // 2w + 1 = 2^e m, m in [1, 2): the uniform is m 2^(e - 33).
    let exponent = |i: usize| 63 - (2 * words[i] as u64 + 1).leading_zeros();
    let m = S::from_fn(|i| {
        let e = exponent(i);
        (2 * words[i] as u64 + 1) as f64 * f64::from_bits(((1023 - e) as u64) << 52)
    });
    let e = S::from_fn(|i| exponent(i) as f64 - 33.0);
    math::ln_scaled(m, e)
}

/// The four standard normals of noise group `group` (channels 4 group .. 4 group + 3) at each
/// lane's control update: lane i draws from seed `seeds[i]` at update `updates[i]`.
#[inline(always)]
pub fn group_normals<S: Real>(
    seeds: &[u64; MAX_LANES],
    updates: &[u64; MAX_LANES],
    group: u32,
) -> [S; 4] {
    let lanes = S::LANES;
    let mut counter = [[0u32; MAX_LANES]; 4];
    let mut key = [[0u32; MAX_LANES]; 2];
    for i in 0..lanes {
        counter[0][i] = updates[i] as u32;
        counter[1][i] = (updates[i] >> 32) as u32;
        counter[2][i] = group;
        key[0][i] = seeds[i] as u32;
        key[1][i] = (seeds[i] >> 32) as u32;
    }
    let words = philox4x32_10_lanes(counter, key, lanes);
    let (z0, z1) = box_muller(&words[0], &words[1]);
    let (z2, z3) = box_muller(&words[2], &words[3]);
    [z0, z1, z2, z3]
}

/// The two standard normals (cosine, sine) of each lane's words `w1`, `w2` by Box-Muller.
#[inline(always)]
fn box_muller<S: Real>(w1: &[u32; MAX_LANES], w2: &[u32; MAX_LANES]) -> (S, S) {
    let scale = 1.0 / 4_294_967_296.0;
    let radius = (S::splat(-2.0) * ln_uniform::<S>(w1)).sqrt();
    let u2 = S::from_fn(|i| (w2[i] as f64 + 0.5) * scale);
    let (sin, cos) = (S::splat(std::f64::consts::TAU) * u2).sin_cos();
    (radius * cos, radius * sin)
}

/// The four normals of noise group `group` at control update `update` of an instance with
/// noise seed `seed` (one lane of [`group_normals`]).
pub fn instance_group_normals(seed: u64, group: u32, update: u64) -> [f64; 4] {
    let mut seeds = [0; MAX_LANES];
    let mut updates = [0; MAX_LANES];
    seeds[0] = seed;
    updates[0] = update;
    group_normals::<f64>(&seeds, &updates, group)
}

/// The standard normal of sensor channel `channel` at control update `update` of an instance
/// with noise seed `seed`.
pub fn channel_normal(seed: u64, channel: u32, update: u64) -> f64 {
    instance_group_normals(seed, channel / GROUP_CHANNELS, update)
        [(channel % GROUP_CHANNELS) as usize]
}

/// Sensor channels: 12 groups of four (see [`crate::sim::sensors::channel`]).
pub const CHANNELS: usize = 48;
const GROUPS: usize = CHANNELS / GROUP_CHANNELS as usize;

/// Every lane's normals of the sensor channels at one control update, drawn a group at a time.
#[derive(Clone, Debug)]
pub struct SensorNormals<S: Real> {
    seeds: [u64; MAX_LANES],
    updates: [u64; MAX_LANES],
    normals: [S; CHANNELS],
    /// Bit g: group g is drawn.
    drawn: u32,
}

impl<S: Real> SensorNormals<S> {
    /// The normals of lane i's seed `seeds[i]` at update `updates[i]`, with the groups of
    /// `groups` (bit g: channels 4g .. 4g + 3) drawn now, in straight-line code; any other is
    /// drawn when first read.
    #[inline(always)]
    pub fn new(seeds: [u64; MAX_LANES], updates: [u64; MAX_LANES], groups: u32) -> Self {
        let mut n = SensorNormals {
            seeds,
            updates,
            normals: [S::zero(); CHANNELS],
            drawn: 0,
        };
        for g in 0..GROUPS {
            if groups & (1 << g) != 0 {
                n.put(g, group_normals(&n.seeds, &n.updates, g as u32));
            }
        }
        n
    }

    fn put(&mut self, group: usize, z: [S; 4]) {
        self.normals[group * 4..group * 4 + 4].copy_from_slice(&z);
        self.drawn |= 1 << group;
    }

    /// A group that [`SensorNormals::new`] was not asked for (kept out of the step's code).
    #[cold]
    #[inline(never)]
    fn draw_late(&mut self, group: usize) {
        let z = group_normals(&self.seeds, &self.updates, group as u32);
        self.put(group, z);
    }

    /// Each lane's standard normal of `channel`.
    #[inline(always)]
    pub fn get(&mut self, channel: u32) -> S {
        let group = (channel / GROUP_CHANNELS) as usize;
        if self.drawn & (1 << group) == 0 {
            self.draw_late(group);
        }
        self.normals[channel as usize]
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
    #[test]
    fn philox_on_lanes_gives_each_lane_the_scalar_block() {
        let mut counter = [[0u32; MAX_LANES]; 4];
        let mut key = [[0u32; MAX_LANES]; 2];
        for i in 0..MAX_LANES {
            let (c, k, _) = KAT[i % 3];
            for w in 0..4 {
                counter[w][i] = c[w].wrapping_add(i as u32);
            }
            key[0][i] = k[0] ^ i as u32;
            key[1][i] = k[1];
        }
        let out = philox4x32_10_lanes(counter, key, MAX_LANES);
        for i in 0..MAX_LANES {
            let scalar = philox4x32_10([0, 1, 2, 3].map(|w| counter[w][i]), [key[0][i], key[1][i]]);
            assert_eq!([0, 1, 2, 3].map(|w| out[w][i]), scalar, "lane {i}");
        }
    }

    /// Words across the range: the edges, every power of two and its neighbours, and a spread.
    fn test_words() -> Vec<u32> {
        let mut words: Vec<u32> =
            vec![0, 1, 2, 3, u32::MAX, u32::MAX - 1, 0x7fff_ffff, 0xb504_f333];
        for b in 0..32 {
            let p = 1u32 << b;
            words.extend([p.wrapping_sub(1), p, p.wrapping_add(1)]);
        }
        words.extend((0..20_000u32).map(|k| k.wrapping_mul(0x9E37_79B9) ^ (k >> 3)));
        words
    }

    fn ulps(a: f64, b: f64) -> f64 {
        (a - b).abs() / (f64::EPSILON * b.abs().max(f64::MIN_POSITIVE))
    }

    #[test]
    fn ln_uniform_is_within_one_ulp_of_the_standard_library() {
        let mut worst = 0.0f64;
        for w in test_words() {
            let mut words = [0u32; MAX_LANES];
            words[0] = w;
            let ours: f64 = ln_uniform(&words);
            let u = (w as f64 + 0.5) * (1.0 / 4_294_967_296.0);
            worst = worst.max(ulps(ours, u.ln()));
        }
        assert!(worst <= 1.0, "worst {worst} ulp");
    }

    #[test]
    fn group_normals_are_box_muller_of_the_block_and_the_same_on_every_lane_width() {
        use crate::real::lanes::Lanes4;
        let words = test_words();
        let mut worst = 0.0f64;
        for (k, chunk) in words.chunks(4).enumerate().take(2000) {
            let mut seeds4 = [0u64; MAX_LANES];
            let mut updates4 = [0u64; MAX_LANES];
            for i in 0..4 {
                seeds4[i] = (chunk[i % chunk.len()] as u64) << 17 | k as u64;
                updates4[i] = (k * 4 + i) as u64 * 0x1_0000_0001;
            }
            let group = (k % 12) as u32;
            let on_lanes: [Lanes4; 4] = group_normals(&seeds4, &updates4, group);
            for i in 0..4 {
                let block = philox4x32_10(
                    [updates4[i] as u32, (updates4[i] >> 32) as u32, group, 0],
                    [seeds4[i] as u32, (seeds4[i] >> 32) as u32],
                );
                let u = |w: u32| (w as f64 + 0.5) * (1.0 / 4_294_967_296.0);
                let reference = |a: u32, b: u32| {
                    let r = (-2.0 * u(a).ln()).sqrt();
                    let t = std::f64::consts::TAU * u(b);
                    [r * t.cos(), r * t.sin()]
                };
                let expected =
                    [reference(block[0], block[1]), reference(block[2], block[3])].concat();
                for slot in 0..4 {
                    let channel = group * GROUP_CHANNELS + slot as u32;
                    let scalar = channel_normal(seeds4[i], channel, updates4[i]);
                    assert_eq!(
                        on_lanes[slot].lane(i).to_bits(),
                        scalar.to_bits(),
                        "lane {i} of channel {channel}"
                    );
                    // Against the standard library's ln, sin and cos: a few ulp of the radius
                    // times the trigonometric value, absolute.
                    let err = (scalar - expected[slot]).abs() / (f64::EPSILON * 8.0);
                    worst = worst.max(err);
                }
            }
        }
        assert!(worst <= 4.0, "worst {worst} (units of 8 eps)");
    }

    #[test]
    fn channel_normals_have_their_moments_and_channels_are_independent() {
        // 4 channels of one group and one of another, 50,000 updates: mean, variance, and the
        // correlation of the cosine and sine normals of a pair, within 5 standard errors.
        let n = 50_000u64;
        let channels = [0u32, 1, 2, 3, 33];
        let mut sum = [0.0f64; 5];
        let mut sum2 = [0.0f64; 5];
        let mut cross = 0.0;
        for update in 0..n {
            let z = channels.map(|c| channel_normal(42, c, update));
            for k in 0..5 {
                sum[k] += z[k];
                sum2[k] += z[k] * z[k];
            }
            cross += z[0] * z[1];
        }
        let m = n as f64;
        for k in 0..5 {
            let mean = sum[k] / m;
            let var = sum2[k] / m - mean * mean;
            assert!(
                mean.abs() < 5.0 / m.sqrt(),
                "channel {}: mean {mean}",
                channels[k]
            );
            assert!(
                (var - 1.0).abs() < 5.0 * (2.0 / m).sqrt(),
                "channel {}: variance {var}",
                channels[k]
            );
        }
        assert!(
            (cross / m).abs() < 5.0 / m.sqrt(),
            "pair correlation {}",
            cross / m
        );
    }
}
