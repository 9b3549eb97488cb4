//! Candidate pairs: the only place that talks to rapier's collision pipeline.
//!
//! Each particle is a kinematic position-based rapier body with a ball collider; each
//! plate a kinematic body with a cuboid collider. [`RapierPairSource`] copies our f64
//! positions into rapier (f32, in millimetres: rapier's broad phase pads every moved
//! box by 0.04 × its length unit, fixed at 1, so a world in metres would make every
//! particle a candidate of every other) and runs the part of rapier's pipeline the
//! engine needs: its broad phase (`BroadPhaseBvh::update`, the incremental BVH over
//! the colliders' boxes grown by the skin), whose pair events it keeps as the set of
//! overlapping boxes. Each overlapping pair's gap is then tested exactly in f64. No
//! narrow phase runs: its contact manifolds (about 5 KB per pair, measured in
//! docs/performance.md) served only to say which pairs were within the skin, and the
//! passes compute every gap and force themselves, in f64, every step.
//!
//! The pair list stays valid while no particle or plate has moved more than half the
//! skin since its reference position (a Verlet list, with a reference per particle:
//! a partial refresh, [`PairSource::refresh`], moves only some of them);
//! [`crate::engine::world::World`] checks that.
//!
//! [`BvhPairSource`] uses only the broad-phase structure rapier's pipeline is built on
//! (parry's BVH, kept between calls and refitted) over the particles' boxes, tests
//! the exact gap in f64, and holds no bodies of its own: its particle handles are
//! given by its owner, so an embedding's particles are the host's own bodies
//! ([`crate::embed`]). [`GridPairSource`] (in [`grid`]) bins the particles into cells,
//! as LIGGGHTS's neighbour lists do, in parallel.
//!
//! All three list the same pairs: every pair whose exact gap is below
//! `prediction_m(skin)` (the boxes' f32 rounding only ever adds overlapping boxes).
//!
//! Which one a world built from a [`crate::engine::world::WorldBuilder`] (a scene's
//! `pair_source`) uses is a [`PairSourceKind`]: rapier's by default, the BVH or the
//! grid where a run wants lighter and faster list updates (docs/performance.md,
//! seventeenth and eighteenth parts). The bits of a run are the same with any.
//!
//! Included: the [`PairSource`] trait, rapier's and the BVH source, [`PairSourceKind`].
//! Not included: the grid (its own file), forces, history (see
//! [`crate::engine::contact::ContactStore`]).

use crate::engine::contact::{PlateView, sphere_plate};
use crate::engine::state::Vec3;
use rapier3d::parry::bounding_volume::Aabb;
use rapier3d::parry::partitioning::{Bvh, BvhBuildStrategy, BvhWorkspace};
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

pub mod grid;
pub use grid::GridPairSource;

/// Length scale of the rapier world: rapier coordinates are millimetres.
pub const RAPIER_UNITS_PER_M: f64 = 1000.0;

/// Candidate pairs, sorted and unique.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Candidates {
    /// Sphere–sphere pairs `[i, j]`, i < j.
    pub spheres: Vec<[u32; 2]>,
    /// Sphere–plate pairs `[particle, plate]`.
    pub plates: Vec<[u32; 2]>,
}

impl Candidates {
    /// The same lists sorted and without repeats, as a source must hand them out.
    pub fn sorted(mut self) -> Self {
        self.spheres.sort_unstable();
        self.spheres.dedup();
        self.plates.sort_unstable();
        self.plates.dedup();
        self
    }
}

/// A source of candidate pairs: everything closer than the skin must be listed.
pub trait PairSource: Send {
    /// Candidate pairs for the current positions: every sphere–sphere pair with gap
    /// below `skin_m` and every sphere–plate pair with gap below `skin_m` (both may
    /// list more).
    fn candidates(
        &mut self,
        position: &[Vec3],
        radius: &[f64],
        plates: &[PlateView],
        skin_m: f64,
    ) -> Candidates;

    /// The same list after only the particles `moved` changed position since the
    /// last call (a partial Verlet refresh, [`crate::engine::world::World`]): every
    /// pair whose gap between the positions given is below `skin_m`. Plates have not
    /// moved. The BVH and the grid list the pairs afresh (the default); the rapier
    /// source hands the broad phase only the moved colliders.
    fn refresh(
        &mut self,
        moved: &[u32],
        position: &[Vec3],
        radius: &[f64],
        plates: &[PlateView],
        skin_m: f64,
    ) -> Candidates {
        let _ = moved;
        self.candidates(position, radius, plates, skin_m)
    }

    /// Rapier handle of each particle's body, if the source has rapier bodies.
    fn particle_handles(&self) -> Vec<RigidBodyHandle>;
}

/// Which source lists a world's candidate pairs. All list the same pairs (the module
/// docs), so a run's bits do not depend on it; what it changes is the memory a world
/// holds and what a list update costs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum PairSourceKind {
    /// rapier's broad phase over one kinematic body and collider per particle and
    /// plate ([`RapierPairSource`]): the incremental BVH, its map of overlapping box
    /// pairs and its add/remove events. The default.
    #[default]
    Rapier,
    /// parry's BVH (the structure rapier's broad phase is built on) over the
    /// particles' boxes, kept and refitted at each list update ([`BvhPairSource`]): no
    /// rapier bodies, colliders or pair map are held. The particles' handles are their
    /// indices ([`BvhPairSource::index_handles`]).
    Bvh,
    /// A grid of cells as wide as the largest sphere plus the reach, each particle
    /// tested against the 27 cells around it ([`GridPairSource`], LIGGGHTS's `neighbor
    /// ... bin`): no tree, parallel over blocks of particles. Handles as for `Bvh`.
    Grid,
}

impl PairSourceKind {
    /// A source of this kind over particles at `position` (m) of radius `radius` (m)
    /// and the plates `plates`.
    pub fn source(
        self,
        position: &[Vec3],
        radius: &[f64],
        plates: &[PlateView],
    ) -> Box<dyn PairSource> {
        match self {
            PairSourceKind::Rapier => Box::new(RapierPairSource::new(position, radius, plates)),
            PairSourceKind::Bvh => Box::new(BvhPairSource::new(BvhPairSource::index_handles(
                position.len(),
            ))),
            PairSourceKind::Grid => Box::new(GridPairSource::new(BvhPairSource::index_handles(
                position.len(),
            ))),
        }
    }
}

/// Each collider's `user_data` is its index: the particle's, or `INDEX_PLATE | plate`.
const INDEX_PLATE: u32 = 1 << 31;

/// Candidate pairs from rapier's broad phase over the particles' and plates'
/// colliders (the default source).
pub struct RapierPairSource {
    /// Rapier bodies: one per particle, then one per plate.
    pub bodies: RigidBodySet,
    /// Rapier colliders.
    pub colliders: ColliderSet,
    broad_phase: BroadPhaseBvh,
    /// The broad phase's prediction distance (mm), set at each call.
    params: IntegrationParameters,
    particle_bodies: Vec<RigidBodyHandle>,
    plate_bodies: Vec<RigidBodyHandle>,
    /// Every collider, particles first: the list handed to the broad phase as moved.
    collider_handles: Vec<ColliderHandle>,
    /// Pairs whose boxes overlap (the broad phase's added pairs less its removed ones),
    /// as `(a << 32) | b` of the colliders' indices with a < b, sorted: 8 B a pair
    /// where a hash set took 18–36 (its buckets and its growth), and read in the
    /// order the candidate lists are sorted in.
    overlapping: Vec<u64>,
    /// Scratch for an update's added and removed keys, and the merged list.
    added: Vec<u64>,
    removed: Vec<u64>,
    merged: Vec<u64>,
    events: Vec<BroadPhasePairEvent>,
    /// Whether the broad phase holds every collider (after the first full listing): a
    /// refresh of a source just made, as after a checkpoint's load, lists in full.
    primed: bool,
}

fn to_rapier(x: &Vec3) -> Vector {
    Vector::new(
        (x.x * RAPIER_UNITS_PER_M) as f32,
        (x.y * RAPIER_UNITS_PER_M) as f32,
        (x.z * RAPIER_UNITS_PER_M) as f32,
    )
}

impl RapierPairSource {
    /// Creates rapier bodies and colliders for the particles and plates.
    pub fn new(position: &[Vec3], radius: &[f64], plates: &[PlateView]) -> Self {
        let mut bodies = RigidBodySet::with_capacity(position.len() + plates.len());
        let mut colliders = ColliderSet::with_capacity(position.len() + plates.len());
        let mut particle_bodies = Vec::with_capacity(position.len());
        let mut collider_handles = Vec::with_capacity(position.len() + plates.len());
        for (k, (x, r)) in position.iter().zip(radius).enumerate() {
            let h = bodies
                .insert(RigidBodyBuilder::kinematic_position_based().translation(to_rapier(x)));
            let c = ColliderBuilder::ball((r * RAPIER_UNITS_PER_M) as f32)
                .active_collision_types(ActiveCollisionTypes::all())
                .user_data(k as u128)
                .build();
            collider_handles.push(colliders.insert_with_parent(c, h, &mut bodies));
            particle_bodies.push(h);
        }
        let mut plate_bodies = Vec::with_capacity(plates.len());
        for (k, p) in plates.iter().enumerate() {
            let h = bodies.insert(
                RigidBodyBuilder::kinematic_position_based().translation(to_rapier(&p.center)),
            );
            let he = p.half_extents * RAPIER_UNITS_PER_M;
            let c = ColliderBuilder::cuboid(he.x as f32, he.y as f32, he.z as f32)
                .active_collision_types(ActiveCollisionTypes::all())
                .user_data((INDEX_PLATE | k as u32) as u128)
                .build();
            collider_handles.push(colliders.insert_with_parent(c, h, &mut bodies));
            plate_bodies.push(h);
        }
        RapierPairSource {
            bodies,
            colliders,
            broad_phase: BroadPhaseBvh::new(),
            params: IntegrationParameters::default(),
            particle_bodies,
            plate_bodies,
            collider_handles,
            overlapping: Vec::new(),
            added: Vec::new(),
            removed: Vec::new(),
            merged: Vec::new(),
            events: Vec::new(),
            primed: false,
        }
    }

    /// Handles of the plates' bodies.
    pub fn plate_handles(&self) -> &[RigidBodyHandle] {
        &self.plate_bodies
    }

    /// Copies positions into rapier's bodies and their colliders (f32, mm).
    pub fn sync_positions(&mut self, position: &[Vec3], plates: &[PlateView]) {
        let centres = position.iter().chain(plates.iter().map(|p| &p.center));
        let bodies = self.particle_bodies.iter().chain(&self.plate_bodies);
        for ((&b, &c), x) in bodies.zip(&self.collider_handles).zip(centres) {
            Self::move_body(&mut self.bodies, &mut self.colliders, b, c, x);
        }
    }

    /// Moves one body and its collider to `x` (m).
    fn move_body(
        bodies: &mut RigidBodySet,
        colliders: &mut ColliderSet,
        b: RigidBodyHandle,
        c: ColliderHandle,
        x: &Vec3,
    ) {
        let x = to_rapier(x);
        if let Some(b) = bodies.get_mut(b) {
            b.set_translation(x, false);
        }
        // The pipeline would carry the body's move to its collider; without it, the
        // collider is moved too.
        if let Some(c) = colliders.get_mut(c) {
            c.set_translation(x);
        }
    }

    /// Our index (particle, or `INDEX_PLATE | plate`) of a collider.
    fn index(&self, c: ColliderHandle) -> u32 {
        self.colliders
            .get(c)
            .map_or(u32::MAX, |c| c.user_data as u32)
    }
}

/// `(old less removed) ∪ added` into `out`, all sorted (the set the broad phase's
/// events leave, as a hash set applying them would hold it: the broad phase never
/// adds a pair it holds nor removes one it does not).
fn merge_overlapping(old: &[u64], removed: &[u64], added: &[u64], out: &mut Vec<u64>) {
    out.clear();
    out.reserve(old.len() + added.len());
    let (mut r, mut a) = (0, 0);
    for &k in old {
        while r < removed.len() && removed[r] < k {
            r += 1;
        }
        if r < removed.len() && removed[r] == k {
            continue;
        }
        while a < added.len() && added[a] < k {
            out.push(added[a]);
            a += 1;
        }
        if a < added.len() && added[a] == k {
            a += 1;
        }
        out.push(k);
    }
    out.extend_from_slice(&added[a..]);
}

/// A pair of collider indices as one key, the smaller first.
fn pair_key(a: u32, b: u32) -> u64 {
    let (a, b) = (a.min(b), a.max(b));
    ((a as u64) << 32) | b as u64
}

impl RapierPairSource {
    /// Runs the broad phase over the colliders `modified` (moved since the last call)
    /// and lists the overlapping boxes' pairs whose exact gap at `position` is within
    /// the reach.
    fn update(
        &mut self,
        modified: &[ColliderHandle],
        position: &[Vec3],
        radius: &[f64],
        plates: &[PlateView],
        skin_m: f64,
    ) -> Candidates {
        let reach = prediction_m(skin_m);
        // Boxes grown by half the prediction distance on each side overlap for every
        // pair closer than it (in this exact form: see `prediction_m`).
        self.params.length_unit = 1.0;
        self.params.normalized_prediction_distance = (reach * RAPIER_UNITS_PER_M) as f32;
        self.events.clear();
        self.broad_phase.update(
            &self.params,
            &self.colliders,
            &self.bodies,
            modified,
            &[],
            &mut self.events,
        );
        self.added.clear();
        self.removed.clear();
        for e in std::mem::take(&mut self.events) {
            let (BroadPhasePairEvent::AddPair(p) | BroadPhasePairEvent::DeletePair(p)) = e;
            let key = pair_key(self.index(p.collider1), self.index(p.collider2));
            match e {
                BroadPhasePairEvent::AddPair(_) => self.added.push(key),
                BroadPhasePairEvent::DeletePair(_) => self.removed.push(key),
            }
        }
        if !(self.added.is_empty() && self.removed.is_empty()) {
            self.added.sort_unstable();
            self.added.dedup();
            self.removed.sort_unstable();
            merge_overlapping(
                &self.overlapping,
                &self.removed,
                &self.added,
                &mut self.merged,
            );
            std::mem::swap(&mut self.overlapping, &mut self.merged);
        }
        let mut out = Candidates::default();
        for &key in &self.overlapping {
            let (a, b) = ((key >> 32) as u32, key as u32);
            match (a & INDEX_PLATE != 0, b & INDEX_PLATE != 0) {
                (false, false)
                    if spheres_in_reach(position, radius, a as usize, b as usize, reach) =>
                {
                    out.spheres.push([a, b]);
                }
                // A particle's index is below every plate's, so the plate is `b`.
                (false, true) => {
                    let k = b & !INDEX_PLATE;
                    if plate_in_reach(position, radius, a as usize, &plates[k as usize], reach) {
                        out.plates.push([a, k]);
                    }
                }
                _ => {}
            }
        }
        // The keys are sorted and unique, so the lists are already (no sort again).
        debug_assert!(out.spheres.is_sorted() && out.plates.is_sorted());
        out
    }
}

impl PairSource for RapierPairSource {
    fn candidates(
        &mut self,
        position: &[Vec3],
        radius: &[f64],
        plates: &[PlateView],
        skin_m: f64,
    ) -> Candidates {
        self.sync_positions(position, plates);
        let all = std::mem::take(&mut self.collider_handles);
        let c = self.update(&all, position, radius, plates, skin_m);
        self.collider_handles = all;
        self.primed = true;
        c
    }

    fn refresh(
        &mut self,
        moved: &[u32],
        position: &[Vec3],
        radius: &[f64],
        plates: &[PlateView],
        skin_m: f64,
    ) -> Candidates {
        if !self.primed {
            return self.candidates(position, radius, plates, skin_m);
        }
        let mut modified = Vec::with_capacity(moved.len());
        for &k in moved {
            let k = k as usize;
            let (b, c) = (self.particle_bodies[k], self.collider_handles[k]);
            Self::move_body(&mut self.bodies, &mut self.colliders, b, c, &position[k]);
            modified.push(c);
        }
        self.update(&modified, position, radius, plates, skin_m)
    }

    fn particle_handles(&self) -> Vec<RigidBodyHandle> {
        self.particle_bodies.clone()
    }
}

/// The prediction distance every source lists pairs within (m): a little more than the
/// skin, so that f32 rounding in rapier never drops a pair.
fn prediction_m(skin_m: f64) -> f64 {
    skin_m * 1.01 + 1e-7
}

/// Whether spheres `i` and `j` are listed: their exact gap is below `reach` (m). Every
/// source takes this one test, so all list the same pairs.
#[inline(always)]
fn spheres_in_reach(position: &[Vec3], radius: &[f64], i: usize, j: usize, reach: f64) -> bool {
    (position[j] - position[i]).norm() - radius[i] - radius[j] < reach
}

/// Whether sphere `i` and plate `p` are listed: the sphere's exact gap to the plate is
/// below `reach` (m).
#[inline(always)]
fn plate_in_reach(position: &[Vec3], radius: &[f64], i: usize, p: &PlateView, reach: f64) -> bool {
    sphere_plate(&position[i], p).1 - radius[i] < reach
}

/// Candidate pairs from a BVH over the particles' boxes (rapier's broad-phase
/// structure, parry's `Bvh`), each pair's gap then tested exactly in f64; no narrow
/// phase, no bodies. The particle handles are its owner's ([`PairSource::particle_handles`]).
///
/// The tree is kept between calls. A call refits it to the new boxes (O(n), the
/// topology unchanged) and builds it afresh (parry's binned build) only every
/// [`BvhPairSource::REFITS_PER_BUILD`] + 1 calls or when the particle count changed:
/// a Verlet list's particles move less than half the skin between updates, so a
/// refitted tree stays nearly as tight as a new one. The tree is then traversed
/// against itself (serial) and the pairs sorted. Which tree answers does not change
/// the list: every pair whose boxes overlap is tested exactly.
pub struct BvhPairSource {
    handles: Vec<RigidBodyHandle>,
    /// The refit's workspace and the traversal's, kept with the tree.
    workspace: BvhWorkspace,
    traversal: BvhWorkspace,
    tree: Option<Bvh>,
    refits: u32,
}

impl BvhPairSource {
    /// Refits of the kept tree between two builds.
    pub const REFITS_PER_BUILD: u32 = 8;

    /// A source whose particle `k` is the body `handles[k]` (of a host's set, say).
    pub fn new(handles: Vec<RigidBodyHandle>) -> Self {
        BvhPairSource {
            handles,
            workspace: BvhWorkspace::default(),
            traversal: BvhWorkspace::default(),
            tree: None,
            refits: 0,
        }
    }

    /// Handles for `n` particles that no rapier set holds: particle `k`'s is the handle
    /// of index `k`, generation 0 (what a bond graph is keyed by where no host's
    /// bodies are).
    pub fn index_handles(n: usize) -> Vec<RigidBodyHandle> {
        (0..n as u32)
            .map(|k| RigidBodyHandle::from_raw_parts(k, 0))
            .collect()
    }

    /// Makes `tree` the tree over `leaves`: the kept one refitted, or a new one.
    fn refit_or_build(&mut self, leaves: &[Aabb]) {
        let keep = self.refits < Self::REFITS_PER_BUILD
            && self
                .tree
                .as_ref()
                .is_some_and(|t| t.leaf_count() as usize == leaves.len());
        if keep {
            let tree = self.tree.as_mut().expect("kept");
            for (k, b) in leaves.iter().enumerate() {
                tree.update_partially_if_present(*b, k as u32, 0.0);
            }
            tree.refit(&mut self.workspace);
            self.refits += 1;
        } else {
            self.tree = Some(Bvh::from_leaves(BvhBuildStrategy::Binned, leaves));
            self.refits = 0;
        }
    }
}

/// A box around `lo..hi` (m) in f32 millimetres, grown by a rounding margin.
fn aabb_mm(lo: Vec3, hi: Vec3) -> Aabb {
    let pad = 1e-4; // mm: far above f32 rounding at the sizes of a DEM specimen
    Aabb::new(
        Vector::new(
            (lo.x * RAPIER_UNITS_PER_M) as f32 - pad,
            (lo.y * RAPIER_UNITS_PER_M) as f32 - pad,
            (lo.z * RAPIER_UNITS_PER_M) as f32 - pad,
        ),
        Vector::new(
            (hi.x * RAPIER_UNITS_PER_M) as f32 + pad,
            (hi.y * RAPIER_UNITS_PER_M) as f32 + pad,
            (hi.z * RAPIER_UNITS_PER_M) as f32 + pad,
        ),
    )
}

impl PairSource for BvhPairSource {
    fn candidates(
        &mut self,
        position: &[Vec3],
        radius: &[f64],
        plates: &[PlateView],
        skin_m: f64,
    ) -> Candidates {
        use rayon::prelude::*;
        let reach = prediction_m(skin_m);
        let half = 0.5 * reach;
        // Boxes grown by half the reach overlap for every pair whose gap is below it.
        let mut leaves = Vec::with_capacity(position.len());
        position
            .par_iter()
            .zip(radius)
            .map(|(x, r)| {
                let e = Vec3::repeat(r + half);
                aabb_mm(x - e, x + e)
            })
            .collect_into_vec(&mut leaves);
        let mut out = Candidates::default();
        if leaves.is_empty() {
            return out;
        }
        self.refit_or_build(&leaves);
        let (bvh, traversal) = (self.tree.as_ref().expect("just made"), &mut self.traversal);
        bvh.traverse_bvtt_single_tree::<false>(traversal, &mut |a, b| {
            let (i, j) = (a.min(b), a.max(b));
            if spheres_in_reach(position, radius, i as usize, j as usize, reach) {
                out.spheres.push([i, j]);
            }
        });
        out.spheres.sort_unstable();
        for (k, p) in plates.iter().enumerate() {
            let e = p.half_extents + Vec3::repeat(half);
            let query = aabb_mm(p.center - e, p.center + e);
            for i in bvh.intersect_aabb(&query) {
                if plate_in_reach(position, radius, i as usize, p, reach) {
                    out.plates.push([i, k as u32]);
                }
            }
        }
        out.plates.sort_unstable();
        out
    }

    fn particle_handles(&self) -> Vec<RigidBodyHandle> {
        self.handles.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The next number in [0, 1) of a linear congruential sequence whose state is `s`.
    fn uniform(s: &mut u64) -> f64 {
        *s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*s >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Moves every coordinate of `x` by a draw in ±`span_m` / 2.
    fn jiggle(x: &mut [Vec3], s: &mut u64, span_m: f64) {
        for p in x.iter_mut() {
            for c in p.iter_mut() {
                *c += (uniform(s) - 0.5) * span_m;
            }
        }
    }

    /// A cloud of spheres (radii 0.8–1.2 mm) in a 12 mm box with a floor plate and a
    /// wall plate, from a fixed linear congruential sequence.
    fn cloud(n: usize, seed: u64) -> (Vec<Vec3>, Vec<f64>, Vec<PlateView>) {
        let mut s = seed;
        let mut next = || uniform(&mut s);
        let mut x = Vec::new();
        let mut r = Vec::new();
        for _ in 0..n {
            x.push(Vec3::new(next(), next(), next()) * 12e-3);
            r.push((0.8 + 0.4 * next()) * 1e-3);
        }
        let plate = |c: [f64; 3], h: [f64; 3]| PlateView {
            center: Vec3::from(c),
            half_extents: Vec3::from(h),
            velocity: Vec3::zeros(),
            material: 0,
            jaw: None,
        };
        let plates = vec![
            plate([6e-3, 6e-3, -1e-3], [8e-3, 8e-3, 1e-3]),
            plate([-1e-3, 6e-3, 6e-3], [1e-3, 8e-3, 8e-3]),
        ];
        (x, r, plates)
    }

    /// Every pair with exact gap below the reach, by testing all of them.
    fn brute_force(x: &[Vec3], r: &[f64], plates: &[PlateView], skin: f64) -> Candidates {
        let reach = prediction_m(skin);
        let mut c = Candidates::default();
        for i in 0..x.len() {
            for j in i + 1..x.len() {
                if (x[j] - x[i]).norm() - r[i] - r[j] < reach {
                    c.spheres.push([i as u32, j as u32]);
                }
            }
            for (k, p) in plates.iter().enumerate() {
                if sphere_plate(&x[i], p).1 - r[i] < reach {
                    c.plates.push([i as u32, k as u32]);
                }
            }
        }
        c.sorted()
    }

    /// Every source lists exactly the pairs closer than the reach, also after the
    /// particles moved (rapier's broad phase then adds and removes pairs
    /// incrementally, the BVH source refits its tree) and for a wider skin than
    /// before.
    #[test]
    fn sources_list_exactly_the_pairs_within_reach() {
        let (mut x, r, mut plates) = cloud(400, 7);
        let mut rapier = RapierPairSource::new(&x, &r, &plates);
        let mut bvh = BvhPairSource::new(Vec::new());
        let mut grid = GridPairSource::new(Vec::new());
        let mut s = 99u64;
        for (round, skin) in [0.1e-3, 0.1e-3, 0.4e-3, 0.05e-3].into_iter().enumerate() {
            let want = brute_force(&x, &r, &plates, skin);
            assert!(want.spheres.len() > 100 && !want.plates.is_empty());
            assert_eq!(
                rapier.candidates(&x, &r, &plates, skin),
                want,
                "round {round}"
            );
            assert_eq!(bvh.candidates(&x, &r, &plates, skin), want, "round {round}");
            assert_eq!(
                grid.candidates(&x, &r, &plates, skin),
                want,
                "round {round}"
            );
            // Move every particle by up to 1.5 mm and the floor up by 0.5 mm.
            jiggle(&mut x, &mut s, 3e-3);
            plates[0].center.z += 0.5e-3;
        }
    }

    /// The BVH source past its builds (refitted trees over many calls) and the grid
    /// with cells widened for a particle far from the others, over particles that
    /// drift, list the pairs all pairs tested give.
    #[test]
    fn kept_trees_and_wide_cells_list_the_same_pairs() {
        let (mut x, mut r, plates) = cloud(300, 3);
        // One particle a metre away: the grid over all of them would be 10⁸ cells of
        // 2.5 mm, so its cells are widened; and a particle twice the others' size.
        x.push(Vec3::new(1.0, 0.5, -0.3));
        r.push(1e-3);
        r[5] = 2.4e-3;
        let mut bvh = BvhPairSource::new(Vec::new());
        let mut grid = GridPairSource::new(Vec::new());
        let mut s = 5u64;
        let rounds = 3 * (BvhPairSource::REFITS_PER_BUILD as usize + 1);
        for round in 0..rounds {
            let want = brute_force(&x, &r, &plates, 0.2e-3);
            assert!(want.spheres.len() > 50);
            assert_eq!(
                bvh.candidates(&x, &r, &plates, 0.2e-3),
                want,
                "round {round}"
            );
            assert_eq!(
                grid.candidates(&x, &r, &plates, 0.2e-3),
                want,
                "round {round}"
            );
            jiggle(&mut x, &mut s, 0.4e-3);
        }
        let none = grid.candidates(&[], &[], &plates, 0.2e-3);
        assert!(none.spheres.is_empty() && none.plates.is_empty());
    }

    /// The grid over particles strung along a line a kilometre long (its cells
    /// widened until the grid is small), with one particle at NaN and one at infinity
    /// (left out of the grid's box, never listed): the pairs all pairs tested give.
    #[test]
    fn the_grid_lists_a_line_and_skips_what_is_not_finite() {
        let mut x: Vec<Vec3> = (0..400)
            .map(|k| Vec3::new(k as f64 * 2.5 * (1.0 + 1e-4 * (k % 7) as f64), 0.0, 0.0) * 1e-3)
            .collect();
        x.push(Vec3::new(1000.0, 0.0, 0.0));
        x.push(Vec3::new(f64::NAN, 0.0, 0.0));
        x.push(Vec3::new(f64::INFINITY, 1.0, 0.0));
        let r = vec![1.2e-3; x.len()];
        let mut grid = GridPairSource::new(Vec::new());
        let want = brute_force(&x, &r, &[], 0.2e-3);
        assert!(want.spheres.len() > 300, "{}", want.spheres.len());
        assert_eq!(grid.candidates(&x, &r, &[], 0.2e-3), want);
        let grid_cells = grid.start.len() - 1;
        assert!(grid_cells <= 4 * x.len() + 64, "{grid_cells} cells");
    }

    /// The sorted merge leaves the set a hash set applying the same events holds.
    #[test]
    fn merging_events_gives_the_set_of_applying_them() {
        use std::collections::BTreeSet;
        let mut seed = 12345u64;
        let mut next = |m: u64| {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) % m
        };
        let mut set: BTreeSet<u64> = BTreeSet::new();
        let mut list: Vec<u64> = Vec::new();
        let mut out = Vec::new();
        for _ in 0..200 {
            let removed: BTreeSet<u64> = set.iter().copied().filter(|_| next(5) == 0).collect();
            let added: BTreeSet<u64> = (0..next(40))
                .map(|_| next(500))
                .filter(|k| !set.contains(k) || removed.contains(k))
                .collect();
            for k in &removed {
                set.remove(k);
            }
            set.extend(&added);
            let (r, a): (Vec<u64>, Vec<u64>) =
                (removed.into_iter().collect(), added.into_iter().collect());
            merge_overlapping(&list, &r, &a, &mut out);
            std::mem::swap(&mut list, &mut out);
            assert_eq!(list, set.iter().copied().collect::<Vec<_>>());
        }
        assert!(list.len() > 50, "the test grows a set ({})", list.len());
    }
}
