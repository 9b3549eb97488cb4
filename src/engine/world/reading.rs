//! What a record reads of one particle or one pair of a [`World`] ([`ParticleRow`],
//! [`PairForces`]), the same whether the world is whole or a rank's part of a split
//! one. Not here: the records that hold them (`scene::run`, `dist`).

use super::World;
use crate::engine::state::Vec3;

/// One particle's state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticleRow {
    pub position: Vec3,
    pub velocity: Vec3,
    pub angular_velocity: Vec3,
    /// The force of the last step (a split world's owner's: all of its pairs).
    pub force: Vec3,
    pub radius: f64,
}

/// One pair's forces on its second (higher-numbered) particle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairForces {
    /// Of its contact; zero if it does not touch.
    pub contact: Vec3,
    /// Of its bond, if it has one.
    pub bond: Option<Vec3>,
}

impl World {
    /// Particle `k`'s row.
    pub fn particle_row(&self, k: usize) -> ParticleRow {
        let (s, m) = (self.state(), self.model());
        ParticleRow {
            position: s.position[k],
            velocity: s.velocity[k],
            angular_velocity: s.angular_velocity[k],
            force: s.force[k],
            radius: m.radius[k],
        }
    }

    /// The forces of the pair `[i, j]` (`i < j`) on `j`, as the last step left them.
    pub fn pair_forces(&self, pair: [u32; 2]) -> PairForces {
        let c = self.contacts();
        let contact = c
            .pairs
            .binary_search(&pair)
            .ok()
            .map_or(Vec3::zeros(), |k| c.result(k).force_j);
        let b = self.bonds();
        let bond = b
            .pairs
            .iter()
            .position(|p| *p == pair)
            .map(|k| b.out[k].force_j);
        PairForces { contact, bond }
    }
}
