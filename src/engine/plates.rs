//! Rigid plates and walls: axis-aligned cuboids with prescribed motion, one z face
//! optionally a curved loading jaw ([`crate::engine::contact::CurvedJaw`]).
//!
//! A plate is fixed, moves at a prescribed velocity, or is driven by a servo to hold
//! a target force along one axis. The reaction force on a plate is the sum of the
//! contact forces it receives from particles (model.md §2c): it gives the stress.

use crate::engine::contact::{PlateContact, PlateView};
use crate::engine::state::Vec3;
use serde::{Deserialize, Serialize};

/// How a plate moves.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum PlateMotion {
    /// Does not move.
    Fixed,
    /// Moves at a constant velocity (m/s).
    Velocity([f64; 3]),
    /// Moves along `axis` (0, 1, 2) so that the force it receives from particles along
    /// that axis approaches `target_force_n`: v = gain × (F − F_target), capped at
    /// `max_speed_m_s` (a numerical servo, as PFC's wall servo).
    ForceControlled {
        /// Axis index.
        axis: usize,
        /// Target force on the plate along the axis (N); negative pushes the plate
        /// towards −axis... i.e. the sign of the particles' push.
        target_force_n: f64,
        /// Servo gain (m/s per N).
        gain_m_per_n_s: f64,
        /// Speed cap (m/s).
        max_speed_m_s: f64,
    },
}

/// A rigid plate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plate {
    /// Name (for outputs).
    pub name: String,
    /// Centre (m).
    pub center: Vec3,
    /// Half extents (m).
    pub half_extents: Vec3,
    /// Prescribed motion.
    pub motion: PlateMotion,
    /// Current velocity (m/s).
    pub velocity: Vec3,
    /// Material index into the model's table.
    pub material: u16,
    /// Friction and damping of particle contacts.
    pub contact: PlateContact,
    /// Force received from particles in the last step (N).
    pub reaction: Vec3,
    /// Displacement since the start (m).
    pub displacement: Vec3,
    /// A curved loading jaw cut into one z face (`None`: flat).
    #[serde(default)]
    pub jaw: Option<crate::engine::contact::CurvedJaw>,
}

impl Plate {
    /// A plate at `center` with half extents `half_extents` (m).
    pub fn new(
        name: &str,
        center: Vec3,
        half_extents: Vec3,
        motion: PlateMotion,
        material: u16,
    ) -> Self {
        let velocity = match motion {
            PlateMotion::Velocity(v) => Vec3::from(v),
            _ => Vec3::zeros(),
        };
        Plate {
            name: name.to_string(),
            center,
            half_extents,
            motion,
            velocity,
            material,
            contact: PlateContact::default(),
            reaction: Vec3::zeros(),
            displacement: Vec3::zeros(),
            jaw: None,
        }
    }

    /// The view the contact pass reads.
    pub fn view(&self) -> PlateView {
        PlateView {
            center: self.center,
            half_extents: self.half_extents,
            velocity: self.velocity,
            material: self.material,
            jaw: self.jaw,
        }
    }

    /// Moves the plate by one step; returns the distance moved (m).
    pub fn advance(&mut self, dt: f64) -> f64 {
        if let PlateMotion::ForceControlled {
            axis,
            target_force_n,
            gain_m_per_n_s,
            max_speed_m_s,
        } = self.motion
        {
            let v = (gain_m_per_n_s * (self.reaction[axis] - target_force_n))
                .clamp(-max_speed_m_s, max_speed_m_s);
            self.velocity = Vec3::zeros();
            self.velocity[axis] = v;
        }
        let dx = self.velocity * dt;
        self.center += dx;
        self.displacement += dx;
        dx.norm()
    }
}

/// Sums the reaction of each plate from the per-pair results of the pairs that touch,
/// in pair order (so the sum is the same whatever the thread count, and whatever
/// pairs that do not touch a candidate list holds: adding their zero could turn a sum
/// of −0 into +0).
pub fn gather_reactions(
    plates: &mut [Plate],
    pairs: &[[u32; 2]],
    contacts: &crate::engine::contact::TouchingContacts,
) {
    for p in plates.iter_mut() {
        p.reaction = Vec3::zeros();
    }
    for (k, _, o) in contacts.iter() {
        plates[pairs[k][1] as usize].reaction += o.force_j;
    }
}
