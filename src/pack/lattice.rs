//! Simple regular specimens for tests and benchmarks.

use crate::engine::state::Vec3;

/// Centres of a face-centred cubic block of touching spheres of radius `r` (m):
/// `nx × ny × nz` cubic cells of side 2√2 r, 4 spheres per cell, corner at the
/// origin plus `r` so every sphere lies in the positive octant. Each interior sphere
/// touches 12 others; solid fraction π/(3√2) ≈ 74 %.
pub fn fcc_block(nx: usize, ny: usize, nz: usize, r: f64) -> Vec<Vec3> {
    let a = 2.0 * std::f64::consts::SQRT_2 * r;
    let basis = [
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(0.5, 0.5, 0.0),
        Vec3::new(0.5, 0.0, 0.5),
        Vec3::new(0.0, 0.5, 0.5),
    ];
    let mut out = Vec::with_capacity(4 * nx * ny * nz);
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                for b in &basis {
                    let c = (Vec3::new(i as f64, j as f64, k as f64) + b) * a;
                    out.push(c + Vec3::new(r, r, r));
                }
            }
        }
    }
    out
}

/// A small deterministic pseudo-random generator (SplitMix64) for test inputs.
#[derive(Clone, Debug)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [−1, 1).
    pub fn symmetric(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}
