//! `dembond pack`: the command-line front end of the generator. The command line speaks
//! millimetres (as the thesis does) and converts to SI here, at the edge; the
//! `--distribution` option takes a RON [`SizeDistribution`] in SI, as scene files do.

use clap::{Args, ValueEnum};

use crate::pack::{Domain, Method, PackSpec, SizeDistribution, pack_with_report};

/// Domain shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Shape {
    /// Upright cylinder, base at z = 0, axis z.
    Cylinder,
    /// Box with a corner at the origin.
    Box,
}

/// Placement method on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum MethodArg {
    /// Geometric advancing front (no overlap, every sphere in contact).
    Constructive,
    /// Collective rearrangement (growth with overlap relaxation).
    Rearrange,
    /// Gravity deposition with the engine, then settling.
    Gravity,
}

/// Arguments of `dembond pack`.
#[derive(Args, Clone, Debug)]
pub struct PackArgs {
    /// Domain shape.
    #[arg(long, value_enum, default_value = "cylinder")]
    pub shape: Shape,
    /// Cylinder radius (mm).
    #[arg(long, default_value_t = 25.0)]
    pub cylinder_radius_mm: f64,
    /// Cylinder height (mm).
    #[arg(long, default_value_t = 80.0)]
    pub height_mm: f64,
    /// Box edges X,Y,Z (mm).
    #[arg(long, value_delimiter = ',', default_values_t = [10.0, 10.0, 10.0])]
    pub box_mm: Vec<f64>,
    /// Mono-disperse particle radius (mm).
    #[arg(long, conflicts_with_all = ["radius_range_mm", "distribution"])]
    pub radius_mm: Option<f64>,
    /// Uniform particle radius range MIN,MAX (mm), by number.
    #[arg(long, value_delimiter = ',', conflicts_with = "distribution")]
    pub radius_range_mm: Option<Vec<f64>>,
    /// A size distribution in RON, SI units, e.g.
    /// `LogNormal(median_radius_m: 5e-4, sigma_ln: 0.2, min_radius_m: 3e-4, max_radius_m: 8e-4, basis: Volume)`.
    #[arg(long)]
    pub distribution: Option<String>,
    /// Placement method.
    #[arg(long, value_enum, default_value = "constructive")]
    pub method: MethodArg,
    /// RNG seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Target solid fraction in (0, 0.74], e.g. 0.528; default: as dense as the method gets.
    #[arg(long)]
    pub target_density: Option<f64>,
    /// Bond gap (mm): pairs closer than this count as bonded (MAXGAP = 0.01 mm).
    #[arg(long, default_value_t = 0.01)]
    pub bond_gap_mm: f64,
    /// Collective rearrangement: stop once every overlap is below this fraction of the
    /// smaller radius.
    #[arg(long, default_value_t = 1e-4)]
    pub overlap_tolerance: f64,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Write the packing to this CSV file (`x_m,y_m,z_m,r_m`).
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
    /// Replace an existing `--out` file (without it, an existing file is refused).
    #[arg(long)]
    pub overwrite: bool,
}

const MM: f64 = 1e-3;

impl PackArgs {
    /// The spec these arguments describe (SI).
    pub fn spec(&self) -> Result<PackSpec, String> {
        let domain = match self.shape {
            Shape::Cylinder => Domain::Cylinder {
                radius_m: self.cylinder_radius_mm * MM,
                height_m: self.height_mm * MM,
            },
            Shape::Box => {
                let b = &self.box_mm;
                if b.len() != 3 {
                    return Err(format!("--box-mm needs 3 values X,Y,Z, got {}", b.len()));
                }
                Domain::Box {
                    size_m: [b[0] * MM, b[1] * MM, b[2] * MM],
                }
            }
        };
        let distribution = if let Some(r) = self.radius_mm {
            SizeDistribution::Mono { radius_m: r * MM }
        } else if let Some(v) = &self.radius_range_mm {
            if v.len() != 2 {
                return Err(format!(
                    "--radius-range-mm needs 2 values MIN,MAX, got {}",
                    v.len()
                ));
            }
            SizeDistribution::Uniform {
                min_radius_m: v[0] * MM,
                max_radius_m: v[1] * MM,
                basis: crate::pack::Basis::Number,
            }
        } else if let Some(s) = &self.distribution {
            ron::from_str(s).map_err(|e| format!("--distribution: {e}"))?
        } else {
            return Err(
                "give the particle size: --radius-mm, --radius-range-mm or --distribution".into(),
            );
        };
        let method = match self.method {
            MethodArg::Constructive => Method::Constructive,
            MethodArg::Rearrange => Method::Rearrange,
            MethodArg::Gravity => Method::GravityDeposition,
        };
        let mut spec = PackSpec::new(domain, distribution, method);
        spec.seed = self.seed;
        spec.target_density = self.target_density;
        spec.bond_gap_m = self.bond_gap_mm * MM;
        spec.overlap_tolerance = self.overlap_tolerance;
        Ok(spec)
    }
}

/// Run `dembond pack`: generate, print the report (text or `--json`), write `--out`.
pub fn run(args: &PackArgs) -> Result<(), String> {
    let spec = args.spec()?;
    // The output's folder is checked before packing (at 161k particles the packing
    // takes 13 s to find out it cannot be written).
    if let Some(path) = &args.out {
        if path.exists() && !args.overwrite {
            return Err(format!(
                "--out {}: the file exists (a previous packing?); replace it with --overwrite, or choose another name",
                path.display()
            ));
        }
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => std::path::Path::new("."),
        };
        let probe = dir.join(format!(".dembond-pack-probe.{}", std::process::id()));
        std::fs::write(&probe, b"").map_err(|e| {
            format!(
                "--out {}: cannot write in {}: {e}",
                path.display(),
                dir.display()
            )
        })?;
        let _ = std::fs::remove_file(&probe);
    }
    let (p, rep) = pack_with_report(&spec).map_err(|e| e.to_string())?;
    if let Some(path) = &args.out {
        p.write_csv(path).map_err(|e| e.to_string())?;
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&rep).map_err(|e| e.to_string())?
        );
    } else {
        println!(
            "{} packing, seed {}: {} particles, density {:.2} %, mean coordination {:.2} at gap {} mm \
             ({} bonds), max overlap {:.2e} R, {:.2} s",
            spec.method,
            spec.seed,
            rep.particle_count,
            100.0 * rep.packing_density,
            rep.mean_coordination,
            rep.bond_gap_m / MM,
            rep.bonded_pairs,
            rep.max_overlap_over_radius,
            rep.wall_time_s.unwrap_or(0.0)
        );
        if let Some(path) = &args.out {
            println!("wrote {}", path.display());
        }
    }
    Ok(())
}
