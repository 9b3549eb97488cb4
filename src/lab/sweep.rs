//! Parametric studies of the compression test (thesis §7.2): one bond parameter varied
//! over a list of values, the test run at each, the results tabulated and plotted.
//! Not here: running the tests (the CLI's `sweep` runs them with their outputs), the
//! protocol ([`super::cylinder`]).
//!
//! Files: `sweep.csv` (one row per value, [`SWEEP_HEADER`]) and
//! `sweep_{peak,modulus,bonds}.{png,svg}`.

use crate::error::{DembondError, Result};
use crate::lab::cylinder::{CylinderTest, Summary};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The parameter a sweep varies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SweepParameter {
    /// The bond radius multiplier λ (SFA): R̄ = λ min(R_A, R_B).
    RadiusMultiplier,
    /// The bonding gap X̄ (MAXGAP), given in mm.
    MaxGapMm,
}

impl SweepParameter {
    /// The parameter's name in files and tables.
    pub fn name(self) -> &'static str {
        match self {
            SweepParameter::RadiusMultiplier => "radius_multiplier",
            SweepParameter::MaxGapMm => "max_gap_mm",
        }
    }

    /// The test with the parameter set to `value` (λ, or X̄ in mm).
    pub fn apply(self, t: &CylinderTest, value: f64) -> CylinderTest {
        let mut t = t.clone();
        match self {
            SweepParameter::RadiusMultiplier => t.bond.radius_multiplier = value,
            SweepParameter::MaxGapMm => t.bond.max_gap_m = value * 1e-3,
        }
        t
    }
}

/// Columns of `sweep.csv`.
pub const SWEEP_HEADER: [&str; 10] = [
    "value",
    "peak_stress_pa",
    "strain_at_peak",
    "young_modulus_pa",
    "poisson_ratio",
    "poisson_ratio_surface",
    "bonds",
    "mean_bond_coordination",
    "broken_bonds",
    "wall_s",
];

/// One value's results.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepRow {
    /// The parameter's value.
    pub value: f64,
    /// Peak stress (Pa).
    pub peak_stress_pa: f64,
    /// Strain at the peak.
    pub strain_at_peak: f64,
    /// Secant modulus at 40 % of the peak (Pa).
    pub young_modulus_pa: f64,
    /// Poisson's ratio (thesis gauge).
    pub poisson_ratio: f64,
    /// Poisson's ratio (surface fit).
    pub poisson_ratio_surface: f64,
    /// Bonds formed.
    pub bonds: usize,
    /// Bonds per particle.
    pub mean_bond_coordination: f64,
    /// Bonds broken.
    pub broken_bonds: usize,
    /// Wall time of the loading (s).
    pub wall_s: f64,
}

impl SweepRow {
    /// The row of a run at `value`.
    pub fn of(value: f64, s: &Summary) -> Self {
        SweepRow {
            value,
            peak_stress_pa: s.peak_stress_pa,
            strain_at_peak: s.strain_at_peak,
            young_modulus_pa: s.young_modulus_pa,
            poisson_ratio: s.poisson_ratio,
            poisson_ratio_surface: s.poisson_ratio_surface,
            bonds: s.bonds,
            mean_bond_coordination: s.mean_bond_coordination,
            broken_bonds: s.broken_bonds_tension + s.broken_bonds_shear,
            wall_s: s.wall_s,
        }
    }

    fn values(&self) -> [f64; 10] {
        [
            self.value,
            self.peak_stress_pa,
            self.strain_at_peak,
            self.young_modulus_pa,
            self.poisson_ratio,
            self.poisson_ratio_surface,
            self.bonds as f64,
            self.mean_bond_coordination,
            self.broken_bonds as f64,
            self.wall_s,
        ]
    }
}

/// Writes `sweep.csv` (atomically) and the plots of peak stress, modulus and bonds
/// against the parameter.
pub fn write_sweep(dir: &Path, p: SweepParameter, rows: &[SweepRow]) -> Result<()> {
    let mut text = String::new();
    text.push_str(&format!("parameter,{}\n", SWEEP_HEADER.join(",")));
    for r in rows {
        let v: Vec<String> = r.values().iter().map(|x| format!("{x}")).collect();
        text.push_str(&format!("{},{}\n", p.name(), v.join(",")));
    }
    let path = dir.join("sweep.csv");
    crate::atomic::write_atomic(&path, text.as_bytes())
        .map_err(|e| DembondError::Other(format!("{}: {e}", path.display())))?;
    plots(dir, p, rows)
}

fn plots(dir: &Path, p: SweepParameter, rows: &[SweepRow]) -> Result<()> {
    use crate::io::plot::{LegendPos, LineChart, Series};
    let x_label = match p {
        SweepParameter::RadiusMultiplier => "bond radius multiplier λ",
        SweepParameter::MaxGapMm => "bonding gap MAXGAP [mm]",
    };
    let pts = |f: fn(&SweepRow) -> f64| rows.iter().map(|r| (r.value, f(r))).collect::<Vec<_>>();
    let charts = [
        (
            "sweep_peak",
            LineChart::new("Peak stress", x_label, "peak stress [MPa]")
                .with(Series::line_points("peak", pts(|r| r.peak_stress_pa / 1e6))),
        ),
        (
            "sweep_modulus",
            LineChart::new("Young's modulus", x_label, "E [GPa]").with(Series::line_points(
                "secant at 40 % of the peak",
                pts(|r| r.young_modulus_pa / 1e9),
            )),
        ),
        (
            "sweep_bonds",
            LineChart::new("Bonds per particle", x_label, "bonds per particle").with(
                Series::line_points("formed", pts(|r| r.mean_bond_coordination)),
            ),
        ),
    ];
    for (name, mut chart) in charts {
        // The curves mostly rise: the legend out of their way.
        chart.legend = LegendPos::LowerRight;
        chart
            .save(dir.join(name))
            .map_err(|e| DembondError::Other(format!("{}: {e}", dir.join(name).display())))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each parameter sets its own field, in its own units.
    #[test]
    fn parameters_set_their_fields() {
        let t = CylinderTest::preset("quick").unwrap();
        let a = SweepParameter::RadiusMultiplier.apply(&t, 0.8);
        assert_eq!(a.bond.radius_multiplier, 0.8);
        assert_eq!(a.bond.max_gap_m, t.bond.max_gap_m);
        let b = SweepParameter::MaxGapMm.apply(&t, 0.05);
        assert!((b.bond.max_gap_m - 5e-5).abs() < 1e-18);
        assert_eq!(b.bond.radius_multiplier, t.bond.radius_multiplier);
    }
}
