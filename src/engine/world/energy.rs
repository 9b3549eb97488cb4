//! Energies of a [`World`]: kinetic (translation and rotation), gravity potential,
//! bond strain energy (each bond law's [`BondLaw::strain_energy`]), contact strain
//! energy (each contact law's [`crate::engine::contact::SpringLaw::strain_energy`],
//! the integral of its own elastic normal force), plate work. Each is an exact sum
//! ([`ExactSum`]) rounded once, so it does not depend on the order of the terms: a
//! split world's ranks sum their parts ([`World::energy_sums_where`]) and merge
//! them into the bits of one world's.

use super::World;
use crate::engine::bond::{BondLaw, ParallelBond};
use crate::engine::contact::sphere_plate;
use crate::engine::exact_sum::ExactSum;
use crate::engine::state::Vec3;
use serde::Serialize;

/// Energies of the system (J).
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Energies {
    /// Translational kinetic energy ½ m v².
    pub kinetic_translation_j: f64,
    /// Rotational kinetic energy ½ I ω².
    pub kinetic_rotation_j: f64,
    /// Elastic energy stored in the bonds.
    pub bond_strain_j: f64,
    /// Elastic energy of Hertz/linear normal springs of touching pairs.
    pub contact_strain_j: f64,
    /// Gravitational potential −m g·x (relative to the origin).
    pub gravity_potential_j: f64,
    /// Work done by the plates on the particles since the start.
    pub plate_work_j: f64,
}

impl Energies {
    /// Kinetic energy, translation + rotation.
    pub fn kinetic_j(&self) -> f64 {
        self.kinetic_translation_j + self.kinetic_rotation_j
    }
}

/// The exact sums behind [`Energies`] (all but the plate work, which is one number
/// for the whole world): what a split world's part sends to be merged.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct EnergySums {
    /// Σ ½ m v².
    pub kinetic_translation: ExactSum,
    /// Σ ½ I ω².
    pub kinetic_rotation: ExactSum,
    /// Σ over bonds of their strain energy.
    pub bond_strain: ExactSum,
    /// Σ over touching contacts of their strain energy.
    pub contact_strain: ExactSum,
    /// Σ −m g·x.
    pub gravity_potential: ExactSum,
}

impl EnergySums {
    /// Adds every term of `other`.
    pub fn merge(&mut self, other: &EnergySums) {
        self.kinetic_translation.merge(&other.kinetic_translation);
        self.kinetic_rotation.merge(&other.kinetic_rotation);
        self.bond_strain.merge(&other.bond_strain);
        self.contact_strain.merge(&other.contact_strain);
        self.gravity_potential.merge(&other.gravity_potential);
    }

    /// Each sum rounded, with `plate_work_j`.
    pub fn energies(&self, plate_work_j: f64) -> Energies {
        Energies {
            kinetic_translation_j: self.kinetic_translation.value(),
            kinetic_rotation_j: self.kinetic_rotation.value(),
            bond_strain_j: self.bond_strain.value(),
            contact_strain_j: self.contact_strain.value(),
            gravity_potential_j: self.gravity_potential.value(),
            plate_work_j,
        }
    }

    /// The five sums as bytes, in field order ([`ExactSum::to_bytes`]).
    pub fn to_bytes(&self) -> Vec<u8> {
        [
            &self.kinetic_translation,
            &self.kinetic_rotation,
            &self.bond_strain,
            &self.contact_strain,
            &self.gravity_potential,
        ]
        .iter()
        .flat_map(|s| s.to_bytes())
        .collect()
    }

    /// What [`EnergySums::to_bytes`] wrote; `None` if `b` is not that.
    pub fn from_bytes(b: &[u8]) -> Option<EnergySums> {
        let (kinetic_translation, b) = ExactSum::from_bytes(b)?;
        let (kinetic_rotation, b) = ExactSum::from_bytes(b)?;
        let (bond_strain, b) = ExactSum::from_bytes(b)?;
        let (contact_strain, b) = ExactSum::from_bytes(b)?;
        let (gravity_potential, b) = ExactSum::from_bytes(b)?;
        b.is_empty().then_some(EnergySums {
            kinetic_translation,
            kinetic_rotation,
            bond_strain,
            contact_strain,
            gravity_potential,
        })
    }
}

impl World {
    /// Energies, each an exact sum rounded once (the same bits in any order).
    pub fn energies(&self) -> Energies {
        self.energies_where(|_| true)
    }

    /// [`World::energies`] counting the particles `counted` names, the bonds and
    /// contacts whose first particle it names (a split world's part counts what it
    /// owns, so the parts' sums add up to the whole's), and the plate work.
    pub(crate) fn energies_where(&self, counted: impl Fn(usize) -> bool + Copy) -> Energies {
        self.energy_sums_where(counted)
            .energies(self.data().plate_work_j)
    }

    /// The exact sums of [`World::energies_where`].
    pub(crate) fn energy_sums_where(&self, counted: impl Fn(usize) -> bool + Copy) -> EnergySums {
        let d = self.data();
        let mut e = self.particle_sums_where(counted);
        if d.effects.bonds {
            for ((p, l), pair) in d
                .bonds
                .props()
                .iter()
                .zip(d.bonds.loads())
                .zip(&d.bonds.pairs)
            {
                if counted(pair[0] as usize) {
                    e.bond_strain.add(ParallelBond::strain_energy(p, &l));
                }
            }
        }
        e.contact_strain = self.contact_strain_energy(counted);
        e
    }

    /// The per-particle part of [`World::energies`]: kinetic (translation, rotation) and
    /// gravity potential of the free particles, one pass over them (the energy-growth
    /// check uses it alone); the pair and plate terms are zero.
    pub(crate) fn particle_energies(&self) -> Energies {
        self.particle_energies_where(|_| true)
    }

    /// [`World::particle_energies`] of the particles `counted` names.
    pub(crate) fn particle_energies_where(&self, counted: impl Fn(usize) -> bool) -> Energies {
        self.particle_sums_where(counted).energies(0.0)
    }

    /// The exact sums of [`World::particle_energies_where`].
    pub(crate) fn particle_sums_where(&self, counted: impl Fn(usize) -> bool) -> EnergySums {
        let d = self.data();
        let (m, s) = (&d.model, &d.state);
        let mut e = EnergySums::default();
        let g = d.effects.gravity.map_or(Vec3::zeros(), Vec3::from);
        let gravity = g != Vec3::zeros();
        for k in 0..m.len() {
            if m.inv_mass[k] == 0.0 || !counted(k) {
                continue;
            }
            e.kinetic_translation
                .add(0.5 * m.mass[k] * s.velocity[k].norm_squared());
            e.kinetic_rotation
                .add(0.5 * m.inertia[k] * s.angular_velocity[k].norm_squared());
            if gravity {
                e.gravity_potential
                    .add(-(m.mass[k] * g.dot(&s.position[k])));
            }
        }
        e
    }

    fn contact_strain_energy(&self, counted: impl Fn(usize) -> bool) -> ExactSum {
        let d = self.data();
        let m = &d.model;
        let s = &d.state;
        let mut total = ExactSum::new();
        let Some(ck) = &self.kernels().contacts else {
            return total;
        };
        for &[i, j] in &d.contacts.pairs {
            let (i, j) = (i as usize, j as usize);
            if !counted(i) {
                continue;
            }
            let dist = (s.position[j] - s.position[i]).norm();
            let delta = m.radius[i] + m.radius[j] - dist;
            if delta > 0.0 {
                total.add(ck.sphere_energy(
                    m.material[i],
                    m.material[j],
                    delta,
                    m.radius[i],
                    m.radius[j],
                ));
            }
        }
        if self.kernels().plates {
            for &[i, k] in &d.plate_contacts.pairs {
                let i = i as usize;
                if !counted(i) {
                    continue;
                }
                let (_, dist) = sphere_plate(&s.position[i], &d.plates[k as usize].view());
                let delta = m.radius[i] - dist;
                if delta > 0.0 {
                    total.add(ck.plate_energy(m.material[i], k as usize, delta, m.radius[i]));
                }
            }
        }
        total
    }
}
