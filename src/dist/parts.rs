//! What moves between ranks when the decomposition changes, and a rank's world made
//! from what it received: particle, bond, contact and plate-contact records keyed by
//! global particle index (and a bond's place in the global bond order), and
//! [`local_data`], which sorts them into the [`WorldData`] of one rank. Not here:
//! who sends what to whom ([`super`]).

use crate::engine::bond::{BondFailure, BondGraph, BondLoad, BondProps};
use crate::engine::contact::{ContactHistory, ContactStore, PairForce, PlateContactStore};
use crate::engine::model::Model;
use crate::engine::state::{State, Vec3};
use crate::engine::world::WorldData;
use crate::error::{DembondError, Result};
use nalgebra::UnitQuaternion;
use rapier3d::prelude::RigidBodyHandle;
use serde::{Deserialize, Serialize};

/// One particle: its constants, its state and its rank from now on.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct ParticleRecord {
    pub(crate) id: u32,
    pub(crate) owner: u32,
    /// Whether the sender owns it: a ghost's copy has the owner's state from the last
    /// ghost update but its own partial force and torque (its pairs with particles
    /// the sender does not hold are missing), so the owner's copy is the one kept.
    pub(crate) from_owner: bool,
    pub(crate) radius: f64,
    pub(crate) mass: f64,
    pub(crate) inv_mass: f64,
    pub(crate) inertia: f64,
    pub(crate) inv_inertia: f64,
    pub(crate) material: u16,
    pub(crate) position: Vec3,
    pub(crate) velocity: Vec3,
    pub(crate) angular_velocity: Vec3,
    pub(crate) orientation: UnitQuaternion<f64>,
    pub(crate) force: Vec3,
    pub(crate) torque: Vec3,
    pub(crate) initial_position: Vec3,
    pub(crate) external_force: Option<Vec3>,
    pub(crate) external_torque: Option<Vec3>,
}

impl ParticleRecord {
    /// Particle `k` of `d`, global index `id`, going to rank `owner`; `from_owner`
    /// if the sender owns it.
    pub(crate) fn of(d: &WorldData, k: usize, id: u32, owner: u32, from_owner: bool) -> Self {
        let (m, s) = (&d.model, &d.state);
        ParticleRecord {
            id,
            owner,
            from_owner,
            radius: m.radius[k],
            mass: m.mass[k],
            inv_mass: m.inv_mass[k],
            inertia: m.inertia[k],
            inv_inertia: m.inv_inertia[k],
            material: m.material[k],
            position: s.position[k],
            velocity: s.velocity[k],
            angular_velocity: s.angular_velocity[k],
            orientation: s.orientation[k],
            force: s.force[k],
            torque: s.torque[k],
            initial_position: s.initial_position[k],
            external_force: d.external_force.as_ref().map(|f| f[k]),
            external_torque: d.external_torque.as_ref().map(|t| t[k]),
        }
    }
}

/// One intact bond: global particle indices (a < b), its place in the global bond
/// order, its constants, load and last result.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct BondRecord {
    pub(crate) pair: [u32; 2],
    pub(crate) serial: u64,
    pub(crate) props: BondProps,
    pub(crate) load: BondLoad,
    pub(crate) out: PairForce,
}

/// One contact that touches (the others have no history to keep): global indices,
/// history, last result. For a plate contact `pair` is `[particle, plate]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct PairRecord {
    pub(crate) pair: [u32; 2],
    pub(crate) history: ContactHistory,
    pub(crate) out: PairForce,
}

/// One bond failure, global indices, with its bond's place in the global order and
/// whether its two particles were on different ranks when it broke.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct FailureRecord {
    pub(crate) serial: u64,
    pub(crate) failure: BondFailure,
    pub(crate) across_ranks: bool,
}

/// Everything one rank hands another at a redistribution (or the root at a gather).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub(crate) struct Part {
    pub(crate) particles: Vec<ParticleRecord>,
    pub(crate) bonds: Vec<BondRecord>,
    pub(crate) contacts: Vec<PairRecord>,
    pub(crate) plate_contacts: Vec<PairRecord>,
    pub(crate) failures: Vec<FailureRecord>,
}

impl Part {
    pub(crate) fn encode(&self) -> Vec<u8> {
        postcard::to_allocvec(self).expect("a part always encodes")
    }

    /// Whether it holds no record.
    pub(crate) fn is_empty(&self) -> bool {
        self.particles.is_empty()
            && self.bonds.is_empty()
            && self.contacts.is_empty()
            && self.plate_contacts.is_empty()
            && self.failures.is_empty()
    }

    pub(crate) fn decode(buf: &[u8]) -> Result<Part> {
        postcard::from_bytes(buf)
            .map_err(|e| DembondError::Other(format!("a rank's part does not decode: {e}")))
    }

    /// The parts received, merged: each particle (its owner's copy), bond and contact
    /// once (several ranks may send the same bond or contact, with the same bits), sorted by global index
    /// (bonds by their global order).
    pub(crate) fn merge(parts: Vec<Part>) -> Part {
        let mut m = Part::default();
        for p in parts {
            m.particles.extend(p.particles);
            m.bonds.extend(p.bonds);
            m.contacts.extend(p.contacts);
            m.plate_contacts.extend(p.plate_contacts);
            m.failures.extend(p.failures);
        }
        // The owner's copy first among equals, and kept.
        m.particles.sort_by_key(|p| (p.id, !p.from_owner));
        m.particles.dedup_by_key(|p| p.id);
        m.bonds.sort_by_key(|b| b.serial);
        m.bonds.dedup_by_key(|b| b.serial);
        m.contacts.sort_by_key(|c| c.pair);
        m.contacts.dedup_by_key(|c| c.pair);
        m.plate_contacts.sort_by_key(|c| c.pair);
        m.plate_contacts.dedup_by_key(|c| c.pair);
        m.failures
            .sort_by_key(|f| (f.failure.step, f.serial, f.failure.particles));
        m
    }
}

/// The whole world's data from every rank's records and `shared`, a world of no
/// particles with what the ranks share and the failures logged before the split
/// ([`super::DistWorld`]'s gather and checkpoints): particles in global order, the
/// failure log in the order one rank logs it (by step, then bond order). `n` is the
/// number of particles the whole world has.
pub(crate) fn whole_data(shared: &WorldData, parts: Vec<Part>, n: usize) -> Result<WorldData> {
    let merged = Part::merge(parts);
    if merged.particles.len() != n {
        return Err(DembondError::Other(format!(
            "gathered {} particles of {n}",
            merged.particles.len()
        )));
    }
    if let Some(k) = merged
        .particles
        .iter()
        .enumerate()
        .position(|(k, p)| p.id as usize != k)
    {
        return Err(DembondError::Other(format!(
            "the ranks' records hold no particle {k}"
        )));
    }
    let (mut data, _) = local_data(shared, &merged);
    data.bonds.broken = shared.bonds.broken.clone();
    data.bonds
        .broken
        .extend(merged.failures.iter().map(|f| f.failure));
    Ok(data)
}

/// A world's data from merged records, as `template` runs (materials, plates, law,
/// effects, time step, skin, time): particles in global order, each index mapped to
/// its place among them; the pair lists hold the touching contacts only and are
/// rebuilt at the first step. Returns the data and each particle's global index.
pub(crate) fn local_data(template: &WorldData, part: &Part) -> (WorldData, Vec<u32>) {
    let ids: Vec<u32> = part.particles.iter().map(|p| p.id).collect();
    let local = |g: u32| -> u32 {
        ids.binary_search(&g)
            .expect("every record's particles are sent with it") as u32
    };
    let n = ids.len();
    let mut model = Model {
        materials: template.model.materials.clone(),
        ..Model::default()
    };
    let mut state = State {
        time_s: template.state.time_s,
        step: template.state.step,
        ..State::default()
    };
    // Every array sized to the part's count, as the builder's (a part is made at each
    // redistribution); the external loads only where the template has them.
    model.reserve_exact(n);
    state.reserve_exact(n);
    let has_ext_f = template.external_force.is_some();
    let has_ext_t = template.external_torque.is_some();
    let mut ext_f = Vec::with_capacity(if has_ext_f { n } else { 0 });
    let mut ext_t = Vec::with_capacity(if has_ext_t { n } else { 0 });
    for p in &part.particles {
        model.radius.push(p.radius);
        model.mass.push(p.mass);
        model.inv_mass.push(p.inv_mass);
        model.inertia.push(p.inertia);
        model.inv_inertia.push(p.inv_inertia);
        model.material.push(p.material);
        state.position.push(p.position);
        state.velocity.push(p.velocity);
        state.angular_velocity.push(p.angular_velocity);
        state.orientation.push(p.orientation);
        state.force.push(p.force);
        state.torque.push(p.torque);
        state.initial_position.push(p.initial_position);
        if has_ext_f {
            ext_f.push(p.external_force.unwrap_or_default());
        }
        if has_ext_t {
            ext_t.push(p.external_torque.unwrap_or_default());
        }
    }
    let mut bonds = BondGraph::new(vec![RigidBodyHandle::invalid(); n]);
    bonds.add(
        part.bonds
            .iter()
            .map(|b| ([local(b.pair[0]), local(b.pair[1])], b.props))
            .collect(),
    );
    for (k, b) in part.bonds.iter().enumerate() {
        bonds.set_load(k, &b.load);
        bonds.out[k] = b.out;
    }
    fn each(c: &[PairRecord]) -> impl ExactSizeIterator<Item = (ContactHistory, PairForce)> + '_ {
        c.iter().map(|c| (c.history, c.out))
    }
    let contacts = ContactStore::from_each(
        part.contacts
            .iter()
            .map(|c| [local(c.pair[0]), local(c.pair[1])])
            .collect(),
        each(&part.contacts),
    );
    let plate_contacts = PlateContactStore::from_each(
        part.plate_contacts
            .iter()
            .map(|c| [local(c.pair[0]), c.pair[1]])
            .collect(),
        each(&part.plate_contacts),
    );
    let data = WorldData {
        reference: state.position.clone(),
        model,
        state,
        bonds,
        contacts,
        plate_contacts,
        plate_reference: template.plates.iter().map(|p| p.center).collect(),
        plates: template.plates.clone(),
        law: template.law,
        effects: template.effects,
        dt: template.dt,
        skin_m: template.skin_m,
        critical: template.critical.clone(),
        counters: template.counters,
        needs_rebuild: true,
        plate_work_j: template.plate_work_j,
        reference_overlap: template.reference_overlap,
        external_force: has_ext_f.then_some(ext_f),
        external_torque: has_ext_t.then_some(ext_t),
    };
    (data, ids)
}
