//! Particles from packings: generated (`Packing` blocks) or read from a CSV file.
//!
//! A `Packing` block maps onto [`crate::pack::PackSpec`] and is generated at load time
//! by [`crate::pack::pack`].

use super::schema::{DistributionDef, DomainDef, MethodDef, PackingBlock};
use std::path::Path;

/// Centres (m) and radii (m).
pub type Packed = (Vec<[f64; 3]>, Vec<f64>);

/// Generates the packing a block describes.
pub fn generate(block: &PackingBlock) -> Result<Packed, String> {
    use crate::pack::{Domain, Method, PackSpec, SizeDistribution};
    let domain = match &block.domain {
        DomainDef::Cylinder { radius_m, height_m } => Domain::Cylinder {
            radius_m: *radius_m,
            height_m: *height_m,
        },
        DomainDef::Box { size_m } => Domain::Box { size_m: *size_m },
    };
    let distribution = match &block.distribution {
        DistributionDef::Mono { radius_m } => SizeDistribution::Mono {
            radius_m: *radius_m,
        },
        DistributionDef::Uniform {
            min_radius_m,
            max_radius_m,
        } => SizeDistribution::Uniform {
            min_radius_m: *min_radius_m,
            max_radius_m: *max_radius_m,
            basis: crate::pack::distribution::Basis::Number,
        },
    };
    let method = match block.method {
        MethodDef::Constructive => Method::Constructive,
        MethodDef::Rearrange => Method::Rearrange,
    };
    let mut spec = PackSpec::new(domain, distribution, method);
    spec.seed = block.seed;
    spec.target_density = block.target_density;
    let p = crate::pack::pack(&spec).map_err(|e| format!("packing: {e}"))?;
    Ok((p.centers, p.radii))
}

/// Checks a block's numbers; `path` names it in problems.
pub fn validate_block(block: &PackingBlock, path: &str, e: &mut Vec<crate::Problem>) {
    match &block.domain {
        DomainDef::Cylinder { radius_m, height_m } => {
            crate::check_positive(e, &format!("{path}.domain.Cylinder.radius_m"), *radius_m);
            crate::check_positive(e, &format!("{path}.domain.Cylinder.height_m"), *height_m);
        }
        DomainDef::Box { size_m } => {
            for (k, s) in size_m.iter().enumerate() {
                crate::check_positive(e, &format!("{path}.domain.Box.size_m[{k}]"), *s);
            }
        }
    }
    match &block.distribution {
        DistributionDef::Mono { radius_m } => {
            crate::check_positive(e, &format!("{path}.distribution.Mono.radius_m"), *radius_m)
        }
        DistributionDef::Uniform {
            min_radius_m,
            max_radius_m,
        } => {
            let p = format!("{path}.distribution.Uniform");
            crate::check_positive(e, &format!("{p}.min_radius_m"), *min_radius_m);
            crate::check_positive(e, &format!("{p}.max_radius_m"), *max_radius_m);
            if max_radius_m < min_radius_m {
                e.push(crate::Problem::new(
                    format!("{p}.max_radius_m"),
                    max_radius_m,
                    "must be ≥ min_radius_m",
                ));
            }
        }
    }
    if let Some(d) = block.target_density
        && !(d.is_finite() && d > 0.0 && d < 0.7405)
    {
        e.push(crate::Problem::new(
            format!("{path}.target_density"),
            d,
            "must be in (0, 0.7405) (the densest sphere packing is π/(3√2))",
        ));
    }
}

/// Reads a packing file (`x_m,y_m,z_m,r_m`, optionally with velocity and angular
/// velocity columns; `#` lines and blank lines skipped: [`crate::pack::read_csv_motion`]).
pub fn read_csv(path: &Path) -> Result<crate::pack::PackingMotion, String> {
    crate::pack::read_csv_motion(path).map_err(|e| e.to_string())
}
