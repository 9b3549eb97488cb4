//! Particles from packings: generated (`Packing` blocks) or read from a CSV file.
//!
//! The packing generator lives in [`crate::pack`] and is not merged yet: until it is,
//! [`generate`] returns [`PACKING_GENERATOR_MISSING`] and a scene with a `Packing`
//! block is refused with that message. When it lands, [`generate`] is the one
//! function to fill in (map [`PackingBlock`] to `pack::PackSpec`, call `pack::pack`).

use super::schema::{DistributionDef, DomainDef, PackingBlock};
use std::path::Path;

/// Why a `Packing` block cannot be used yet.
pub const PACKING_GENERATOR_MISSING: &str = "packing blocks need the packing generator (crate::pack), which is not merged yet; \
     use a PackingFile or an Explicit list meanwhile";

/// Centres (m) and radii (m).
pub type Packed = (Vec<[f64; 3]>, Vec<f64>);

/// Generates the packing a block describes.
pub fn generate(block: &PackingBlock) -> Result<Packed, String> {
    // Checked here so the checks are in place when the generator lands.
    let _ = (&block.domain, &block.distribution, block.method, block.seed);
    Err(PACKING_GENERATOR_MISSING.to_string())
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

/// Reads a packing CSV: header `x_m,y_m,z_m,r_m`, then one particle per line.
/// Errors name the file and line.
pub fn read_csv(path: &Path) -> Result<Packed, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut lines = text.lines().enumerate();
    let header = lines
        .next()
        .map(|(_, l)| l.trim().to_string())
        .unwrap_or_default();
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    if cols != ["x_m", "y_m", "z_m", "r_m"] {
        return Err(format!(
            "{}:1: header must be `x_m,y_m,z_m,r_m`, found `{header}`",
            path.display()
        ));
    }
    let (mut centers, mut radii) = (Vec::new(), Vec::new());
    for (k, line) in lines {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let v: Result<Vec<f64>, _> = line.split(',').map(|s| s.trim().parse::<f64>()).collect();
        match v {
            Ok(v) if v.len() == 4 => {
                centers.push([v[0], v[1], v[2]]);
                radii.push(v[3]);
            }
            _ => {
                return Err(format!(
                    "{}:{}: expected 4 numbers, found `{line}`",
                    path.display(),
                    k + 1
                ));
            }
        }
    }
    Ok((centers, radii))
}
