//! Candidate pairs: the only place that talks to rapier's collision pipeline.
//!
//! Each particle is a kinematic position-based rapier body with a ball collider; each
//! plate a kinematic body with a cuboid collider. [`RapierPairSource`] copies our f64
//! positions into rapier (f32, in millimetres: rapier's broad phase pads every moved
//! box by 0.04 × its length unit, fixed at 1, so a world in metres would make every
//! particle a candidate of every other), runs `CollisionPipeline::step` with the skin
//! as prediction distance, and hands out the pairs that have contact points as plain
//! sorted indices. Forces never use rapier's distances: the passes compute exact gaps
//! in f64 every step.
//!
//! The pair list stays valid while no particle or plate has moved more than half the
//! skin since it was built (a Verlet list); [`crate::engine::world::World`] checks that.
//!
//! [`BvhPairSource`] uses only the broad-phase structure rapier's pipeline is built on
//! (parry's BVH) over the particles' and plates' boxes, tests the exact gap in f64, and
//! keeps no narrow-phase state and no bodies of its own: its particle handles are
//! given by its owner, so an embedding's particles are the host's own bodies
//! ([`crate::embed`]).
//!
//! Included: the [`PairSource`] trait and the two implementations. Not included:
//! forces, history (see [`crate::engine::contact::ContactStore`]).

use crate::engine::contact::{PlateView, sphere_box};
use crate::engine::state::Vec3;
use rapier3d::parry::bounding_volume::Aabb;
use rapier3d::parry::partitioning::{Bvh, BvhBuildStrategy, BvhWorkspace};
use rapier3d::prelude::*;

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

    /// Rapier handle of each particle's body, if the source has rapier bodies.
    fn particle_handles(&self) -> Vec<RigidBodyHandle>;
}

const KIND_PLATE: u128 = 1 << 64;

/// Candidate pairs from rapier's `CollisionPipeline` (the default source).
pub struct RapierPairSource {
    /// Rapier bodies: one per particle, then one per plate.
    pub bodies: RigidBodySet,
    /// Rapier colliders.
    pub colliders: ColliderSet,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    islands: IslandManager,
    pipeline: CollisionPipeline,
    particle_bodies: Vec<RigidBodyHandle>,
    plate_bodies: Vec<RigidBodyHandle>,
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
        for (k, (x, r)) in position.iter().zip(radius).enumerate() {
            let h = bodies
                .insert(RigidBodyBuilder::kinematic_position_based().translation(to_rapier(x)));
            let c = ColliderBuilder::ball((r * RAPIER_UNITS_PER_M) as f32)
                .active_collision_types(ActiveCollisionTypes::all())
                .user_data(k as u128)
                .build();
            colliders.insert_with_parent(c, h, &mut bodies);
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
                .user_data(KIND_PLATE | k as u128)
                .build();
            colliders.insert_with_parent(c, h, &mut bodies);
            plate_bodies.push(h);
        }
        RapierPairSource {
            bodies,
            colliders,
            broad_phase: BroadPhaseBvh::new(),
            narrow_phase: NarrowPhase::new(),
            islands: IslandManager::new(),
            pipeline: CollisionPipeline::new(),
            particle_bodies,
            plate_bodies,
        }
    }

    /// Handles of the plates' bodies.
    pub fn plate_handles(&self) -> &[RigidBodyHandle] {
        &self.plate_bodies
    }

    /// Copies positions into rapier's bodies (f32, mm).
    pub fn sync_positions(&mut self, position: &[Vec3], plates: &[PlateView]) {
        for (h, x) in self.particle_bodies.iter().zip(position) {
            if let Some(b) = self.bodies.get_mut(*h) {
                b.set_translation(to_rapier(x), false);
            }
        }
        for (h, p) in self.plate_bodies.iter().zip(plates) {
            if let Some(b) = self.bodies.get_mut(*h) {
                b.set_translation(to_rapier(&p.center), false);
            }
        }
    }
}

impl PairSource for RapierPairSource {
    fn candidates(
        &mut self,
        position: &[Vec3],
        _radius: &[f64],
        plates: &[PlateView],
        skin_m: f64,
    ) -> Candidates {
        self.sync_positions(position, plates);
        // A little more than the skin, so that f32 rounding never drops a pair (the
        // same distance as `prediction_m`, in this exact form: the pair lists, and so
        // every result, depend on its last bit).
        let prediction = (skin_m * RAPIER_UNITS_PER_M * 1.01 + 1e-4) as f32;
        self.pipeline.step(
            prediction,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &(),
            &(),
        );
        let mut out = Candidates::default();
        for pair in self.narrow_phase.contact_pairs() {
            if !pair.manifolds().iter().any(|m| !m.points.is_empty()) {
                continue;
            }
            let (Some(c1), Some(c2)) = (
                self.colliders.get(pair.collider1),
                self.colliders.get(pair.collider2),
            ) else {
                continue;
            };
            let (u1, u2) = (c1.user_data, c2.user_data);
            match (u1 & KIND_PLATE != 0, u2 & KIND_PLATE != 0) {
                (false, false) => {
                    let (a, b) = (u1 as u32, u2 as u32);
                    out.spheres.push([a.min(b), a.max(b)]);
                }
                (false, true) => out.plates.push([u1 as u32, (u2 & 0xffff_ffff) as u32]),
                (true, false) => out.plates.push([u2 as u32, (u1 & 0xffff_ffff) as u32]),
                (true, true) => {}
            }
        }
        out.sorted()
    }

    fn particle_handles(&self) -> Vec<RigidBodyHandle> {
        self.particle_bodies.clone()
    }
}

/// The prediction distance both sources list pairs within (m): a little more than the
/// skin, so that f32 rounding in rapier never drops a pair.
fn prediction_m(skin_m: f64) -> f64 {
    skin_m * 1.01 + 1e-7
}

/// Candidate pairs from a BVH over the particles' boxes (rapier's broad-phase
/// structure, parry's `Bvh`), each pair's gap then tested exactly in f64; no narrow
/// phase, no bodies. The particle handles are its owner's ([`PairSource::particle_handles`]).
pub struct BvhPairSource {
    handles: Vec<RigidBodyHandle>,
    workspace: BvhWorkspace,
}

impl BvhPairSource {
    /// A source whose particle `k` is the body `handles[k]` (of a host's set, say).
    pub fn new(handles: Vec<RigidBodyHandle>) -> Self {
        BvhPairSource {
            handles,
            workspace: BvhWorkspace::default(),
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
        let reach = prediction_m(skin_m);
        let half = 0.5 * reach;
        // Boxes grown by half the reach overlap for every pair whose gap is below it.
        let leaves: Vec<Aabb> = position
            .iter()
            .zip(radius)
            .map(|(x, r)| {
                let e = Vec3::repeat(r + half);
                aabb_mm(x - e, x + e)
            })
            .collect();
        let mut out = Candidates::default();
        if leaves.is_empty() {
            return out;
        }
        let bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &leaves);
        bvh.traverse_bvtt_single_tree::<false>(&mut self.workspace, &mut |a, b| {
            let (i, j) = (a.min(b) as usize, a.max(b) as usize);
            let gap = (position[j] - position[i]).norm() - radius[i] - radius[j];
            if gap < reach {
                out.spheres.push([i as u32, j as u32]);
            }
        });
        for (k, p) in plates.iter().enumerate() {
            let e = p.half_extents + Vec3::repeat(half);
            let query = aabb_mm(p.center - e, p.center + e);
            for i in bvh.intersect_aabb(&query) {
                let i = i as usize;
                let (_, dist) = sphere_box(&position[i], p);
                if dist - radius[i] < reach {
                    out.plates.push([i as u32, k as u32]);
                }
            }
        }
        out.sorted()
    }

    fn particle_handles(&self) -> Vec<RigidBodyHandle> {
        self.handles.clone()
    }
}
