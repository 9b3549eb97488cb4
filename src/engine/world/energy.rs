//! Energies of a [`World`], summed in particle and pair order (deterministic): kinetic
//! (translation and rotation), gravity potential, bond strain energy (each bond law's
//! [`BondLaw::strain_energy`]), contact strain energy (each contact law's
//! [`crate::engine::contact::SpringLaw::strain_energy`], the integral of its own
//! elastic normal force), plate work.

use super::World;
use crate::engine::bond::{BondLaw, ParallelBond};
use crate::engine::contact::sphere_plate;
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

impl World {
    /// Energies, summed in particle and pair order (deterministic).
    pub fn energies(&self) -> Energies {
        self.energies_where(|_| true)
    }

    /// [`World::energies`] counting the particles `counted` names, the bonds and
    /// contacts whose first particle it names (a split world's part counts what it
    /// owns, so the parts' sums add up to the whole's), and the plate work.
    pub(crate) fn energies_where(&self, counted: impl Fn(usize) -> bool + Copy) -> Energies {
        let d = self.data();
        let mut e = self.particle_energies_where(counted);
        e.plate_work_j = d.plate_work_j;
        if d.effects.bonds {
            for ((p, l), pair) in d
                .bonds
                .props()
                .iter()
                .zip(d.bonds.loads())
                .zip(&d.bonds.pairs)
            {
                if counted(pair[0] as usize) {
                    e.bond_strain_j += ParallelBond::strain_energy(p, &l);
                }
            }
        }
        e.contact_strain_j = self.contact_strain_energy(counted);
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
        let d = self.data();
        let (m, s) = (&d.model, &d.state);
        let mut e = Energies::default();
        let g = d.effects.gravity.map_or(Vec3::zeros(), Vec3::from);
        for k in 0..m.len() {
            if m.inv_mass[k] == 0.0 || !counted(k) {
                continue;
            }
            e.kinetic_translation_j += 0.5 * m.mass[k] * s.velocity[k].norm_squared();
            e.kinetic_rotation_j += 0.5 * m.inertia[k] * s.angular_velocity[k].norm_squared();
            e.gravity_potential_j -= m.mass[k] * g.dot(&s.position[k]);
        }
        e
    }

    fn contact_strain_energy(&self, counted: impl Fn(usize) -> bool) -> f64 {
        let d = self.data();
        let m = &d.model;
        let s = &d.state;
        let Some(ck) = &self.kernels().contacts else {
            return 0.0;
        };
        let mut total = 0.0;
        for &[i, j] in &d.contacts.pairs {
            let (i, j) = (i as usize, j as usize);
            if !counted(i) {
                continue;
            }
            let dist = (s.position[j] - s.position[i]).norm();
            let delta = m.radius[i] + m.radius[j] - dist;
            if delta > 0.0 {
                total += ck.sphere_energy(
                    m.material[i],
                    m.material[j],
                    delta,
                    m.radius[i],
                    m.radius[j],
                );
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
                    total += ck.plate_energy(m.material[i], k as usize, delta, m.radius[i]);
                }
            }
        }
        total
    }
}
