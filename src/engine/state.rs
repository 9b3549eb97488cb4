//! The state: what evolves during a run, struct-of-arrays in f64.
//!
//! Each `Vec` has length `n_particles`; vectors are `(n_particles × 3)` as
//! `Vec<Vector3<f64>>`. Velocities are leapfrog half-step values: after step k they
//! are v(t_k + dt/2) while positions are x(t_{k+1}).

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// A 3-vector of f64 (SI units).
pub type Vec3 = Vector3<f64>;

/// Evolving per-particle quantities (SI units).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct State {
    /// Centre position x (m).
    pub position: Vec<Vec3>,
    /// Velocity v (m/s).
    pub velocity: Vec<Vec3>,
    /// Angular velocity ω (rad/s).
    pub angular_velocity: Vec<Vec3>,
    /// Orientation (integrated from ω; spheres are isotropic, so it only matters for
    /// output and for a host application).
    pub orientation: Vec<UnitQuaternion<f64>>,
    /// Resultant force of the last step (N).
    pub force: Vec<Vec3>,
    /// Resultant torque of the last step (N·m).
    pub torque: Vec<Vec3>,
    /// Position at the start of the run, for displacements (m).
    pub initial_position: Vec<Vec3>,
    /// Simulated time (s).
    pub time_s: f64,
    /// Steps taken.
    pub step: u64,
}

impl State {
    /// Room for `additional` more particles in every array, exactly: a world built
    /// from a known count holds no growth slack (pushing one at a time doubles the
    /// arrays, up to 64 % spare at 160,000 particles, 18 MB of the build's peak).
    pub fn reserve_exact(&mut self, additional: usize) {
        self.position.reserve_exact(additional);
        self.initial_position.reserve_exact(additional);
        self.velocity.reserve_exact(additional);
        self.angular_velocity.reserve_exact(additional);
        self.orientation.reserve_exact(additional);
        self.force.reserve_exact(additional);
        self.torque.reserve_exact(additional);
    }

    /// Appends a particle at rest or with the given velocities.
    pub fn push_particle(&mut self, x: Vec3, v: Vec3, w: Vec3) {
        self.position.push(x);
        self.initial_position.push(x);
        self.velocity.push(v);
        self.angular_velocity.push(w);
        self.orientation.push(UnitQuaternion::identity());
        self.force.push(Vec3::zeros());
        self.torque.push(Vec3::zeros());
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.position.len()
    }

    /// Whether there is no particle.
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }
}
