//! Which physics a scene asks for, and what each pass did.
//!
//! [`Effects`] is the scene's list of switches; [`crate::engine::kernels`] turns it,
//! once per run, into the compiled passes. [`PassCounters`] add up the items each
//! kernel reports it processed (the kernels count what their compiled slots did), so
//! it is testable that an off effect did no work.

use serde::{Deserialize, Serialize};

/// The effects of a scene. Everything off costs nothing.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Effects {
    /// Gravity acceleration (m/s²), or none.
    pub gravity: Option<[f64; 3]>,
    /// Integrate rotations (off: ω stays as given, no torque is used).
    pub rotation: bool,
    /// Track each sphere's orientation quaternion (needs `rotation`). No force of a
    /// sphere depends on it (bonds and contacts use positions and angular velocities):
    /// it is for hosts that show the particles' poses, as an embedding's do
    /// ([`crate::embed`] turns it on). Off, the orientations stay as built.
    pub orientation: bool,
    /// Coulomb-limited tangential contact springs.
    pub friction: bool,
    /// Rolling resistance at contacts.
    pub rolling_resistance: bool,
    /// Twisting resistance at contacts.
    pub twisting_resistance: bool,
    /// Parallel bonds (formed at the start if the scene has bond parameters).
    pub bonds: bool,
    /// Local damping α (Potyondy & Cundall), or none.
    pub local_damping: Option<f64>,
    /// Viscous damping c (1/s), or none.
    pub viscous_damping_per_s: Option<f64>,
    /// Sphere–plate contacts.
    pub plates: bool,
}

impl Default for Effects {
    fn default() -> Self {
        Effects {
            gravity: None,
            rotation: true,
            orientation: false,
            friction: true,
            rolling_resistance: false,
            twisting_resistance: false,
            bonds: true,
            local_damping: None,
            viscous_damping_per_s: None,
            plates: true,
        }
    }
}

impl Effects {
    /// Checks the values.
    pub fn validate(&self, path: &str, errors: &mut Vec<crate::Problem>) {
        if let Some(g) = self.gravity {
            for (k, c) in g.iter().enumerate() {
                if !c.is_finite() {
                    errors.push(crate::Problem::new(
                        format!("{path}.gravity[{k}]"),
                        c,
                        "must be finite",
                    ));
                }
            }
        }
        if let Some(a) = self.local_damping {
            crate::check_range(errors, &format!("{path}.local_damping"), a, 0.0, 1.0);
        }
        if let Some(c) = self.viscous_damping_per_s {
            crate::check_non_negative(errors, &format!("{path}.viscous_damping_per_s"), c);
        }
        // Rolling and twisting resistance are moments: without rotation they would be
        // computed and thrown away.
        if !self.rotation {
            for (on, name) in [
                (self.rolling_resistance, "rolling_resistance"),
                (self.twisting_resistance, "twisting_resistance"),
                (self.orientation, "orientation"),
            ] {
                if on {
                    errors.push(crate::Problem::new(
                        format!("{path}.{name}"),
                        true,
                        "needs rotation: true (it acts through moments, which are not integrated with rotation off)",
                    ));
                }
            }
        }
    }
}

/// Items processed by each pass and slot since the world was built.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PassCounters {
    /// Pair-list updates: full rebuilds and partial refreshes ([`crate::engine::world::PairListUpdates`] tells them apart).
    pub pair_rebuilds: u64,
    /// Contacts (sphere–sphere and sphere–plate) that ended, by steps they lasted.
    pub contact_durations: crate::engine::contact::ContactDurations,
    /// Bond updates.
    pub bonds: u64,
    /// Sphere–sphere pair evaluations.
    pub contacts: u64,
    /// Sphere–plate pair evaluations.
    pub plate_contacts: u64,
    /// Pair evaluations (spheres and plates) that found the pair touching.
    pub touching: u64,
    /// Pair evaluations that ran the friction slot.
    pub friction: u64,
    /// Pair evaluations that ran the rolling slot.
    pub rolling: u64,
    /// Pair evaluations that ran the twisting slot.
    pub twisting: u64,
    /// Particles gathered.
    pub gather: u64,
    /// Particles that received gravity.
    pub gravity: u64,
    /// Particles integrated.
    pub integrate: u64,
    /// Particles whose rotation was integrated.
    pub rotation: u64,
    /// Particles whose orientation was integrated.
    pub orientation: u64,
    /// Particles locally damped.
    pub local_damping: u64,
    /// Particles viscously damped.
    pub viscous_damping: u64,
}

impl PassCounters {
    /// Adds what a sphere–sphere pass reported.
    pub fn add_contacts(&mut self, n: &crate::engine::contact::PassCount) {
        self.contacts += n.pairs;
        self.add_slots(n);
    }

    /// Adds what a sphere–plate pass reported.
    pub fn add_plate_contacts(&mut self, n: &crate::engine::contact::PassCount) {
        self.plate_contacts += n.pairs;
        self.add_slots(n);
    }

    fn add_slots(&mut self, n: &crate::engine::contact::PassCount) {
        self.touching += n.touching;
        self.contact_durations = self.contact_durations.merged(&n.ended);
        self.friction += n.friction;
        self.rolling += n.rolling;
        self.twisting += n.twisting;
    }

    /// Adds what an integration reported.
    pub fn add_integration(&mut self, n: &crate::engine::integrate::IntegrateCount) {
        self.integrate += n.integrated;
        self.rotation += n.rotation;
        self.orientation += n.orientation;
        self.local_damping += n.local_damping;
        self.viscous_damping += n.viscous_damping;
    }
}
