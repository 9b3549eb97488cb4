//! dembond: a discrete element method engine for bonded-particle materials.
//! (crate docs are completed as the modules land)

pub mod output;
pub mod pack;
