//! Particle generation (packings). Being written.
