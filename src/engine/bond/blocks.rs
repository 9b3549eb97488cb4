//! Bonds in structure-of-arrays blocks of [`LANES`]: the constants the parallel-bond
//! pass reads ([`PropBlock`], kept per block or shared by every bond in a
//! [`PropStore`]) and the evolving loads ([`LoadBlock`]), bond `b` in lane `b % LANES`
//! of block `b / LANES`, so one pass of the vector units advances [`LANES`] bonds.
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

/// The constants the pass reads, stored per bond or shared. Where every bond has the
/// same constants but its rest length (one material and one radius: every preset's
/// specimen), the pass reads one [`PropBlock`] for all of them and 8 B a bond of rest
/// lengths, instead of 80 B a bond. The pass sees the same values either way, so the
/// same bits.
#[derive(Clone, Debug, PartialEq)]
pub enum PropStore {
    /// A block of constants per block of bonds.
    PerBond(Vec<PropBlock>),
    /// One block of constants for every bond (its rest lengths unused) and each
    /// block's rest lengths.
    Shared {
        /// The constants every bond has, in every lane.
        common: Box<PropBlock>,
        /// d₀ (m) of each block's bonds (spare lanes repeat the block's first).
        rest_length: Vec<Lanes>,
    },
}

impl Default for PropStore {
    fn default() -> Self {
        PropStore::PerBond(Vec::new())
    }
}

/// What the pass reads of a run of blocks' constants ([`PropStore::view`]).
#[derive(Clone, Copy)]
pub enum PropView<'a> {
    /// A block of constants per block.
    PerBond(&'a [PropBlock]),
    /// One block of constants and each block's rest lengths.
    Shared(&'a PropBlock, &'a [Lanes]),
}

impl PropView<'_> {
    /// The number of blocks it covers.
    pub fn len(&self) -> usize {
        match self {
            PropView::PerBond(b) => b.len(),
            PropView::Shared(_, r) => r.len(),
        }
    }

    /// Whether it covers no block.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The blocks `range` of it.
    pub fn slice(&self, range: std::ops::Range<usize>) -> Self {
        match *self {
            PropView::PerBond(b) => PropView::PerBond(&b[range]),
            PropView::Shared(c, r) => PropView::Shared(c, &r[range]),
        }
    }
}

/// The bits of lane `l`'s constants but its rest length.
fn constant_bits(p: &PropBlock, l: usize) -> [u64; 9] {
    [
        p.kn_area[l],
        p.ks_area[l],
        p.kn_inertia[l],
        p.ks_polar[l],
        p.tension_per_n[l],
        p.bending2_per_nm2[l],
        p.shear2_per_n2[l],
        p.twist_per_nm[l],
        p.friction_per_n[l],
    ]
    .map(f64::to_bits)
}

/// Whether bond `p` gives the pass `common`'s constants (but its rest length), bit for
/// bit.
fn has_constants(common: &PropBlock, p: &BondProps) -> bool {
    let mut b = PropBlock::default();
    b.set(0, p);
    constant_bits(&b, 0) == constant_bits(common, 0)
}

impl PropStore {
    /// The store of `props`: shared where every bond's constants but its rest length
    /// are the first bond's, bit for bit.
    pub fn of(props: &[BondProps]) -> PropStore {
        let Some(p0) = props.first() else {
            return PropStore::PerBond(Vec::new());
        };
        let mut common = PropBlock::default();
        for l in 0..LANES {
            common.set(l, p0);
        }
        if !props.iter().all(|p| has_constants(&common, p)) {
            return PropStore::PerBond(prop_blocks(props));
        }
        let mut s = PropStore::Shared {
            common: Box::new(common),
            rest_length: Vec::new(),
        };
        s.fill(props, 0..blocks_for(props.len()));
        s
    }

    /// The number of blocks.
    pub fn len(&self) -> usize {
        self.view().len()
    }

    /// Whether it holds no block.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// A block of constants per block, whatever the store (what the pass reads of
    /// each block; the tests compare stores by it).
    #[cfg(test)]
    pub(crate) fn expanded(&self) -> Vec<PropBlock> {
        match self {
            PropStore::PerBond(b) => b.clone(),
            PropStore::Shared {
                common,
                rest_length,
            } => rest_length
                .iter()
                .map(|r: &Lanes| {
                    let mut b: PropBlock = **common;
                    b.rest_length = *r;
                    b
                })
                .collect(),
        }
    }

    /// What the pass reads.
    pub fn view(&self) -> PropView<'_> {
        match self {
            PropStore::PerBond(b) => PropView::PerBond(b),
            PropStore::Shared {
                common,
                rest_length,
            } => PropView::Shared(common, rest_length),
        }
    }

    /// Rewrites the blocks `range` from `props`, the store as long as `props` needs
    /// (blocks past it dropped). A bond of the range whose constants are not the
    /// shared ones turns the store into one per bond.
    pub fn refill(&mut self, props: &[BondProps], range: std::ops::Range<usize>) {
        let bonds = (range.start * LANES).min(props.len())..(range.end * LANES).min(props.len());
        if let PropStore::Shared { common, .. } = self
            && !props[bonds].iter().all(|p| has_constants(common, p))
        {
            *self = PropStore::PerBond(prop_blocks(props));
            return;
        }
        self.fill(props, range);
    }

    /// [`PropStore::refill`] once the range's bonds are known to fit the store.
    fn fill(&mut self, props: &[BondProps], range: std::ops::Range<usize>) {
        let nb = blocks_for(props.len());
        match self {
            PropStore::PerBond(blocks) => {
                blocks.resize(nb, PropBlock::default());
                fill_prop_blocks(blocks, props, range);
            }
            PropStore::Shared { rest_length, .. } => {
                rest_length.resize(nb, [0.0; LANES]);
                for k in range {
                    let chunk = &props[k * LANES..(k * LANES + LANES).min(props.len())];
                    for (l, r) in rest_length[k].iter_mut().enumerate() {
                        *r = chunk.get(l).unwrap_or(&chunk[0]).rest_length;
                    }
                }
            }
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

    /// Bonds of one radius share their constants: the store holds one block and the
    /// rest lengths, and reads as the per-bond blocks would. Rewriting blocks keeps it
    /// shared while the bonds' constants are the shared ones; a bond of another radius
    /// turns it into one block per block of bonds, the same values.
    #[test]
    fn shared_constants_read_as_per_bond_blocks() {
        let bond = crate::engine::bond::ParallelBond::default();
        let mut props: Vec<BondProps> = (0..10)
            .map(|k| bond.props(1e-3, 1e-3, 2e-3 + 1e-6 * k as f64))
            .collect();
        let mut store = PropStore::of(&props);
        assert!(matches!(store, PropStore::Shared { .. }));
        assert_eq!(store.len(), 3);
        assert_eq!(store.expanded(), prop_blocks(&props));
        // Two bonds go (as after failures) and one changes its rest length only.
        props.drain(2..4);
        props[1].rest_length = 2.5e-3;
        store.refill(&props, 0..blocks_for(props.len()));
        assert!(matches!(store, PropStore::Shared { .. }));
        assert_eq!(store.expanded(), prop_blocks(&props));
        // A bond of another radius.
        props[6] = bond.props(1e-3, 1.2e-3, 2.2e-3);
        store.refill(&props, 1..2);
        assert!(matches!(store, PropStore::PerBond(_)));
        assert_eq!(store.expanded(), prop_blocks(&props));
        assert!(matches!(PropStore::of(&props), PropStore::PerBond(_)));
    }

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
