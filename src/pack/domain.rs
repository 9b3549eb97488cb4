//! The region a packing fills.

use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::PackError;

/// A closed region to fill with spheres. Metres.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Domain {
    /// Upright circular cylinder: axis z, base at z = 0, centred on x = y = 0.
    Cylinder {
        /// Radius (m).
        radius_m: f64,
        /// Height (m).
        height_m: f64,
    },
    /// Axis-aligned box with one corner at the origin: `[0, size_m[0]] × … `.
    Box {
        /// Edge lengths along x, y, z (m).
        size_m: [f64; 3],
    },
}

/// A wall of a domain, as seen by a sphere centre.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Wall {
    /// Half-space `n · x ≥ d` (n the inward unit normal).
    Plane { n: [f64; 3], d: f64 },
    /// Inside of the upright cylinder `x² + y² ≤ radius²`.
    CylinderSide { radius: f64 },
}

impl Wall {
    /// Gap between a sphere (centre `c`, radius `r`) and the wall; negative if it
    /// pokes through.
    #[inline]
    pub(crate) fn gap(&self, c: &[f64; 3], r: f64) -> f64 {
        match *self {
            Wall::Plane { n, d } => n[0] * c[0] + n[1] * c[1] + n[2] * c[2] - d - r,
            Wall::CylinderSide { radius } => radius - (c[0] * c[0] + c[1] * c[1]).sqrt() - r,
        }
    }
}

impl Domain {
    /// Check the dimensions; the error names the field and the value.
    pub fn validate(&self) -> Result<(), PackError> {
        let check = |field: &str, v: f64| {
            if !v.is_finite() || v <= 0.0 {
                Err(PackError::Invalid {
                    field: field.to_string(),
                    value: v.to_string(),
                    reason: "must be a finite length > 0 (m)".into(),
                })
            } else {
                Ok(())
            }
        };
        match self {
            Domain::Cylinder { radius_m, height_m } => {
                check("domain.radius_m", *radius_m)?;
                check("domain.height_m", *height_m)
            }
            Domain::Box { size_m } => {
                for (i, s) in size_m.iter().enumerate() {
                    check(&format!("domain.size_m[{i}]"), *s)?;
                }
                Ok(())
            }
        }
    }

    /// Volume (m³): π R² H or the product of the edges.
    pub fn volume_m3(&self) -> f64 {
        match self {
            Domain::Cylinder { radius_m, height_m } => {
                std::f64::consts::PI * radius_m * radius_m * height_m
            }
            Domain::Box { size_m } => size_m[0] * size_m[1] * size_m[2],
        }
    }

    /// Axis-aligned bounding box `(min, max)` (m).
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        match self {
            Domain::Cylinder { radius_m, height_m } => (
                [-radius_m, -radius_m, 0.0],
                [*radius_m, *radius_m, *height_m],
            ),
            Domain::Box { size_m } => ([0.0; 3], *size_m),
        }
    }

    /// The smallest dimension: diameter or height of a cylinder, shortest edge of a box.
    pub fn min_dimension_m(&self) -> f64 {
        match self {
            Domain::Cylinder { radius_m, height_m } => (2.0 * radius_m).min(*height_m),
            Domain::Box { size_m } => size_m[0].min(size_m[1]).min(size_m[2]),
        }
    }

    /// Largest radius of a sphere that fits: half the smallest dimension.
    pub fn largest_sphere_radius_m(&self) -> f64 {
        0.5 * self.min_dimension_m()
    }

    /// All walls, the floor `z = 0` first and the lid `z = H` last.
    pub(crate) fn walls(&self) -> Vec<Wall> {
        match self {
            Domain::Cylinder { radius_m, height_m } => vec![
                Wall::Plane {
                    n: [0.0, 0.0, 1.0],
                    d: 0.0,
                },
                Wall::CylinderSide { radius: *radius_m },
                Wall::Plane {
                    n: [0.0, 0.0, -1.0],
                    d: -height_m,
                },
            ],
            Domain::Box { size_m } => vec![
                Wall::Plane {
                    n: [0.0, 0.0, 1.0],
                    d: 0.0,
                },
                Wall::Plane {
                    n: [1.0, 0.0, 0.0],
                    d: 0.0,
                },
                Wall::Plane {
                    n: [-1.0, 0.0, 0.0],
                    d: -size_m[0],
                },
                Wall::Plane {
                    n: [0.0, 1.0, 0.0],
                    d: 0.0,
                },
                Wall::Plane {
                    n: [0.0, -1.0, 0.0],
                    d: -size_m[1],
                },
                Wall::Plane {
                    n: [0.0, 0.0, -1.0],
                    d: -size_m[2],
                },
            ],
        }
    }

    /// Smallest gap between a sphere and the walls (m); ≥ 0 when the whole sphere is
    /// inside, negative by how far it pokes out.
    pub fn wall_gap_m(&self, c: &[f64; 3], r: f64) -> f64 {
        match self {
            Domain::Cylinder { radius_m, height_m } => {
                let side = radius_m - (c[0] * c[0] + c[1] * c[1]).sqrt() - r;
                side.min(c[2] - r).min(height_m - c[2] - r)
            }
            Domain::Box { size_m } => {
                let mut g = f64::INFINITY;
                for k in 0..3 {
                    g = g.min(c[k] - r).min(size_m[k] - c[k] - r);
                }
                g
            }
        }
    }

    /// Is the whole sphere inside, up to `tol_m` (m)?
    pub fn contains_sphere(&self, c: &[f64; 3], r: f64, tol_m: f64) -> bool {
        self.wall_gap_m(c, r) >= -tol_m
    }

    /// A uniformly random centre for a sphere of radius `r` wholly inside (rejection
    /// sampling in the bounding box for the cylinder). `r` must fit.
    pub fn random_centre<R: rand::Rng + ?Sized>(&self, r: f64, rng: &mut R) -> [f64; 3] {
        match self {
            Domain::Cylinder { radius_m, height_m } => {
                let rc = (radius_m - r).max(0.0);
                loop {
                    let x = (2.0 * rng.random::<f64>() - 1.0) * rc;
                    let y = (2.0 * rng.random::<f64>() - 1.0) * rc;
                    if x * x + y * y <= rc * rc {
                        let z = r + rng.random::<f64>() * (height_m - 2.0 * r).max(0.0);
                        return [x, y, z];
                    }
                }
            }
            Domain::Box { size_m } => {
                let mut c = [0.0; 3];
                for k in 0..3 {
                    c[k] = r + rng.random::<f64>() * (size_m[k] - 2.0 * r).max(0.0);
                }
                c
            }
        }
    }
}
