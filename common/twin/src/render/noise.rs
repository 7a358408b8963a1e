//! Sensor noise: a precomputed table of Gaussian samples, read per frame at a
//! pseudo-random offset per row, so a frame's noise costs one saturating add
//! per byte and is a pure function of `(seed, seq)`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Length of the random part of the table; rows start anywhere in it.
const SPAN: usize = 1 << 20;

/// Gaussian noise samples in digital numbers (0–255 scale), rounded to `i8`.
#[derive(Debug, Clone)]
pub struct NoiseTable {
    table: Vec<i8>,
    row_bytes: usize,
    seed: u64,
}

impl NoiseTable {
    /// A table of noise with standard deviation `sigma` (DN) for rows of
    /// `row_bytes` bytes. `sigma = 0` gives no noise.
    pub fn new(seed: u64, sigma: f64, row_bytes: usize) -> NoiseTable {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let n = SPAN + row_bytes;
        let mut table = Vec::with_capacity(n);
        while table.len() < n {
            // Box–Muller, both outputs.
            let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
            let u2: f64 = rng.gen();
            let r = (-2.0 * u1.ln()).sqrt() * sigma;
            let a = std::f64::consts::TAU * u2;
            for z in [r * a.cos(), r * a.sin()] {
                if table.len() < n {
                    table.push(z.round().clamp(-127.0, 127.0) as i8);
                }
            }
        }
        NoiseTable {
            table,
            row_bytes,
            seed,
        }
    }

    /// The noise of frame `seq`: one offset into the table per row.
    pub fn frame(&self, seq: u64, height: u32) -> FrameNoise<'_> {
        let offsets = (0..height as u64)
            .map(|y| (mix(self.seed ^ mix(seq) ^ mix(y.wrapping_add(0x5851_f42d))) as usize) % SPAN)
            .collect();
        FrameNoise {
            table: &self.table,
            offsets,
            row_bytes: self.row_bytes,
        }
    }
}

/// The noise of one frame.
#[derive(Debug)]
pub struct FrameNoise<'a> {
    table: &'a [i8],
    offsets: Vec<usize>,
    row_bytes: usize,
}

impl FrameNoise<'_> {
    /// Row `y`'s noise, one sample per byte of the row.
    #[inline]
    pub fn row(&self, y: usize) -> &[i8] {
        let o = self.offsets[y];
        &self.table[o..o + self.row_bytes]
    }

    /// `out = saturate(src + noise)` for row `y`.
    #[inline]
    pub fn add_row(&self, y: usize, src: &[u8], out: &mut [u8]) {
        for ((o, &s), &n) in out.iter_mut().zip(src).zip(self.row(y)) {
            *o = add_sat(s, n);
        }
    }
}

/// `v + n`, clamped to 0–255.
#[inline]
pub fn add_sat(v: u8, n: i8) -> u8 {
    (v as i16 + n as i16).clamp(0, 255) as u8
}

/// SplitMix64's finaliser: a cheap, well-mixed hash of a 64-bit value.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}
