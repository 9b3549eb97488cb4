//! The engine core: everything a step needs, and nothing above it.
//!
//! Data flows one way: [`model`] (constants) and [`state`] (what evolves), both
//! struct-of-arrays in f64 → passes, plain functions over slices that write one result
//! per pair or per particle ([`contact`], [`bond`], [`integrate`]) → the [`kernels`]
//! table that picks, once per run, the compiled pass for each enabled effect → the
//! stepper ([`world`]). [`pairs`] is the only module that talks to rapier;
//! [`checkpoint`] turns a world into bytes and back. Not here: files other than
//! checkpoints, scenes, packings, lab protocols, the command line.

pub mod bond;
pub mod checkpoint;
pub mod contact;
pub mod csr;
pub mod effects;
pub mod exact_sum;
pub mod integrate;
pub mod kernels;
pub mod model;
pub mod pairs;
pub mod plates;
pub mod resolution;
pub mod sanity;
pub mod simd;
pub mod state;
pub mod timestep;
pub mod world;
