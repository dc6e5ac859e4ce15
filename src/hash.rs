//! 64-bit FNV-1a: the hash of chunk specs, manifests, configs and resolved scenarios. It sits
//! below every layer that hashes (the sweep config hashes its base scenario, the manifest its
//! config, a study its request), so none of them imports another for it.

/// 64-bit FNV-1a, streaming.
#[derive(Clone, Copy, Debug)]
pub struct Fnv1a(u64);

impl Default for Fnv1a {
    fn default() -> Self {
        Self::new()
    }
}

impl Fnv1a {
    pub fn new() -> Self {
        Fnv1a(0xcbf2_9ce4_8422_2325)
    }

    pub fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    pub fn finish(&self) -> u64 {
        self.0
    }
}

/// 64-bit FNV-1a over `parts`, each closed by a separator byte.
pub fn fnv1a(parts: &[&[u8]]) -> u64 {
    let mut h = Fnv1a::new();
    for part in parts {
        h.write(part);
        h.write(&[0xff]);
    }
    h.finish()
}
