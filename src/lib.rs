//! dembond: a discrete element method engine for bonded-particle materials.
//! (crate docs are completed as the modules land)

pub mod bond;
pub mod broadphase;
pub mod contact;
pub mod csr;
pub mod effects;
pub mod embed;
pub mod error;
pub mod experiments;
pub mod integrate;
pub mod interrupt;
pub mod measure;
pub mod model;
pub mod output;
pub mod pack;
pub mod plates;
pub mod scene;
pub mod state;
pub mod timestep;
pub mod world;

pub use error::{DembondError, Problem, Result, check_non_negative, check_positive, check_range};
