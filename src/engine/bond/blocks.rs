//! Bonds in structure-of-arrays blocks of [`LANES`]: the constants the parallel-bond
//! pass reads ([`PropBlock`]) and the evolving loads ([`LoadBlock`]), bond `b` in
//! lane `b % LANES` of block `b / LANES`, so one pass of the vector units advances
//! [`LANES`] bonds.
//!
//! Holds the layout and the conversions between a lane and the per-bond values
//! ([`BondProps`], [`BondLoad`]) that the rest of the engine, the checkpoints and the
//! public API see. Not here: the arithmetic ([`super::lanes`]), the graph
//! ([`super::BondGraph`]).
//!
//! The last block's unused lanes repeat the block's first bond (its constants and
//! particles), so they compute finite values that nobody reads.

use super::{BondLoad, BondProps};
use crate::engine::state::Vec3;

/// Bonds per block: four f64 lanes, one AVX2 register ([`crate::engine::simd`]).
pub use crate::engine::simd::{LANES, Lanes};

/// What the pass reads of [`LANES`] bonds' constants: 80 B per bond, where
/// [`BondProps`] holds 144 (its strengths, radius, area and moments of area are for
/// the failure log, the energies and the critical step, not for the pass).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(64))]
pub struct PropBlock {
    /// k̄n A (N/m).
    pub kn_area: Lanes,
    /// k̄s A (N/m).
    pub ks_area: Lanes,
    /// k̄n I (N·m/rad).
    pub kn_inertia: Lanes,
    /// k̄s J (N·m/rad).
    pub ks_polar: Lanes,
    /// d₀ (m).
    pub rest_length: Lanes,
    /// 1 / (A σ̄c) (1/N): [`BondProps::failure_scale`]`[0]`.
    pub tension_per_n: Lanes,
    /// (β̄ R̄ / (I σ̄c))² (1/(N·m)²): `failure_scale[1]` squared.
    pub bending2_per_nm2: Lanes,
    /// (1 / (A c̄))² (1/N²): `failure_scale[2]` squared.
    pub shear2_per_n2: Lanes,
    /// β̄ R̄ / (J c̄) (1/(N·m)): `failure_scale[3]`.
    pub twist_per_nm: Lanes,
    /// tan φ̄ / (A c̄) (1/N): `failure_scale[4]`.
    pub friction_per_n: Lanes,
}

impl PropBlock {
    /// Writes bond `p`'s constants into lane `l`. The squares are the products the
    /// scalar failure test forms (`fs[1] * fs[1]`), so both give the same bits.
    pub fn set(&mut self, l: usize, p: &BondProps) {
        let fs = &p.failure_scale;
        self.kn_area[l] = p.kn_area;
        self.ks_area[l] = p.ks_area;
        self.kn_inertia[l] = p.kn_inertia;
        self.ks_polar[l] = p.ks_polar;
        self.rest_length[l] = p.rest_length;
        self.tension_per_n[l] = fs[0];
        self.bending2_per_nm2[l] = fs[1] * fs[1];
        self.shear2_per_n2[l] = fs[2] * fs[2];
        self.twist_per_nm[l] = fs[3];
        self.friction_per_n[l] = fs[4];
    }
}

/// The loads of [`LANES`] bonds (a [`BondLoad`] per lane): 64 B per bond.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(64))]
pub struct LoadBlock {
    /// F̄n (N), tension positive.
    pub normal_force: Lanes,
    /// F̄s on B (N), x, y, z.
    pub shear_force: [Lanes; 3],
    /// M̄n on B (N·m).
    pub twist_moment: Lanes,
    /// M̄s on B (N·m), x, y, z.
    pub bend_moment: [Lanes; 3],
}

impl LoadBlock {
    /// The load of lane `l`.
    pub fn get(&self, l: usize) -> BondLoad {
        let v = |c: &[Lanes; 3]| Vec3::new(c[0][l], c[1][l], c[2][l]);
        BondLoad {
            normal_force: self.normal_force[l],
            shear_force: v(&self.shear_force),
            twist_moment: self.twist_moment[l],
            bend_moment: v(&self.bend_moment),
        }
    }

    /// Writes `load` into lane `l`.
    pub fn set(&mut self, l: usize, load: &BondLoad) {
        self.normal_force[l] = load.normal_force;
        self.twist_moment[l] = load.twist_moment;
        for c in 0..3 {
            self.shear_force[c][l] = load.shear_force[c];
            self.bend_moment[c][l] = load.bend_moment[c];
        }
    }
}

/// Number of blocks that hold `n` bonds.
pub fn blocks_for(n: usize) -> usize {
    n.div_ceil(LANES)
}

/// The constant blocks of `props` (the last block's spare lanes repeat its first bond).
pub fn prop_blocks(props: &[BondProps]) -> Vec<PropBlock> {
    let mut blocks = vec![PropBlock::default(); blocks_for(props.len())];
    fill_prop_blocks(&mut blocks, props, 0..blocks_for(props.len()));
    blocks
}

/// Rewrites the blocks `range` of `blocks` from `props` (the last block's spare lanes
/// repeat its first bond), leaving the others as they are.
pub fn fill_prop_blocks(
    blocks: &mut [PropBlock],
    props: &[BondProps],
    range: std::ops::Range<usize>,
) {
    for k in range {
        let chunk = &props[k * LANES..(k * LANES + LANES).min(props.len())];
        for l in 0..LANES {
            blocks[k].set(l, chunk.get(l).unwrap_or(&chunk[0]));
        }
    }
}

/// The load blocks of `loads` (spare lanes zero).
pub fn load_blocks(loads: &[BondLoad]) -> Vec<LoadBlock> {
    let mut blocks = vec![LoadBlock::default(); blocks_for(loads.len())];
    for (b, l) in loads.iter().enumerate() {
        blocks[b / LANES].set(b % LANES, l);
    }
    blocks
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_round_trip_and_spare_lanes_repeat_the_first_bond() {
        let bond = crate::engine::bond::ParallelBond::default();
        let props: Vec<BondProps> = (0..6)
            .map(|k| bond.props(1e-3, 1e-3 * (1.0 + 0.1 * k as f64), 2.1e-3))
            .collect();
        let blocks = prop_blocks(&props);
        assert_eq!(blocks.len(), 2);
        for (b, p) in props.iter().enumerate() {
            assert_eq!(blocks[b / LANES].rest_length[b % LANES], p.rest_length);
            assert_eq!(blocks[b / LANES].kn_area[b % LANES], p.kn_area);
        }
        assert_eq!(blocks[1].kn_area[2], props[4].kn_area);
        assert_eq!(blocks[1].kn_area[3], props[4].kn_area);
        let loads: Vec<BondLoad> = (0..5)
            .map(|k| BondLoad {
                normal_force: k as f64,
                shear_force: Vec3::new(1.0, 2.0, 3.0) * k as f64,
                twist_moment: -(k as f64),
                bend_moment: Vec3::new(-1.0, 0.5, 7.0) * k as f64,
            })
            .collect();
        let lb = load_blocks(&loads);
        for (b, l) in loads.iter().enumerate() {
            assert_eq!(lb[b / LANES].get(b % LANES), *l);
        }
    }
}
