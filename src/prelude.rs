//! The names most programs need, in one `use dembond::prelude::*;`: building and
//! stepping a world, its materials, laws and effects, plates, bonds, and embedding it
//! in a rapier application.

pub use crate::embed::{DemMaterial, DemMaterialBuilder};
pub use crate::engine::bond::{BondFailure, BondRadiusRule, FailureMode, ParallelBond};
pub use crate::engine::contact::{
    ContactModel, Dmt, HertzMindlin, LinearSpringDashpot, PlateContact, PlateStiffness,
};
pub use crate::engine::effects::Effects;
pub use crate::engine::model::Material;
pub use crate::engine::plates::{Plate, PlateMotion};
pub use crate::engine::state::Vec3;
pub use crate::engine::world::{ParticleSpec, TimeStep, World, WorldBuilder};
pub use crate::error::{DembondError, Result};
