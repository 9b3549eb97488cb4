//! Lab tests as protocols over a [`crate::world::World`], and simple specimens.

pub mod calibrate;
pub mod cylinder;
pub mod cylinder_checkpoint;
pub mod cylinder_output;
pub mod specimens;
pub mod three_particle;
