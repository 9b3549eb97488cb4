//! Calibration: from target concrete properties to bond parameters.
//!
//! The thesis calibrated by hand, guided by its two- and three-particle studies
//! (chapter 4). Those give the starting relations used here:
//! - strength scales with the bond strengths (Table 9: failure force = σ̄c π R̄²), so
//!   σ̄c and τ̄c are scaled together by target / measured strength;
//! - stiffness scales with G_b (Table 5: δ = F L / (G_b A)); with the strength held,
//!   the strain at peak goes as 1/G_b, so G_b is scaled by measured / target strain
//!   (or by target / measured Young's modulus when that is the target). The particles'
//!   Young's modulus is scaled with it: it sets the Hertz springs, above all the
//!   particle–plate ones, whose seating is a large part of the measured strain (first
//!   trials with G_b alone: ×4 on G_b moved the secant modulus only from 5.6 to
//!   6.8 GPa on the 40 × 12.5 mm specimen);
//! - Poisson's ratio falls as k̄s/k̄n grows (the three-particle statics,
//!   docs/three-particle.md), so k̄s/k̄n is moved by secant steps on ν(k̄s/k̄n), the
//!   first step a proportional guess.
//!
//! Trials run on a small, fast specimen (a cylinder of `calibration_height_m` ×
//! `calibration_radius_m`). Specimen size matters (a 40 × 12.5 mm cylinder is about
//! twice as strong as the 80 × 25 mm one with the same bonds), so it is measured, not
//! assumed: after the small-specimen loop converges, one full-size run gives the ratio
//! of each property between the sizes (an offset for ν); the small-specimen targets
//! are corrected by it and the loop runs again, up to `max_passes` times, until a
//! full-size run — the verification — meets every target.
//!
//! Every trial is appended to `trials.jsonl` in the output folder; a calibration
//! started again in the same folder continues from its last trial.

use super::cylinder::{self, CylinderTest, Summary};
use crate::error::{DembondError, Result};
use crate::io::write_json;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What to calibrate to (any subset; at least one).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Targets {
    /// Uniaxial compressive strength (Pa).
    pub strength_pa: Option<f64>,
    /// Secant Young's modulus at 40 % of the peak (Pa).
    pub young_modulus_pa: Option<f64>,
    /// Poisson's ratio (surface fit).
    pub poisson_ratio: Option<f64>,
    /// Axial strain at the peak.
    pub strain_at_peak: Option<f64>,
}

/// Tolerances: relative for strength, modulus and strain, absolute for ν.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tolerances {
    /// Relative tolerance on strength.
    pub strength: f64,
    /// Relative tolerance on Young's modulus.
    pub young_modulus: f64,
    /// Absolute tolerance on Poisson's ratio.
    pub poisson_ratio: f64,
    /// Relative tolerance on strain at peak.
    pub strain_at_peak: f64,
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances {
            strength: 0.05,
            young_modulus: 0.10,
            poisson_ratio: 0.02,
            strain_at_peak: 0.10,
        }
    }
}

/// The parameters a calibration moves: the bonds, and the particles' Young's modulus
/// (which sets the contact and particle–plate springs) scaled with G_b.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BondKnobs {
    /// G_b (Pa).
    pub modulus_pa: f64,
    /// Particle Young's modulus E (Pa), moved in proportion to G_b.
    pub particle_modulus_pa: f64,
    /// k̄s/k̄n.
    pub stiffness_ratio: f64,
    /// σ̄c (Pa).
    pub tensile_strength_pa: f64,
    /// τ̄c (Pa).
    pub shear_strength_pa: f64,
}

/// The measured properties of one run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Measured {
    /// Peak stress (Pa).
    pub strength_pa: f64,
    /// Secant modulus at 40 % (Pa).
    pub young_modulus_pa: f64,
    /// Poisson's ratio (surface fit).
    pub poisson_ratio: f64,
    /// Strain at peak.
    pub strain_at_peak: f64,
}

impl Measured {
    fn of(s: &Summary) -> Self {
        Measured {
            strength_pa: s.peak_stress_pa,
            young_modulus_pa: s.young_modulus_pa,
            poisson_ratio: s.poisson_ratio_surface,
            strain_at_peak: s.strain_at_peak,
        }
    }
}

/// One trial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    /// Trial number (from 1).
    pub index: usize,
    /// "small" or "full".
    pub specimen: String,
    /// Which pass (1: raw targets; 2: targets corrected by the measured size effect).
    pub pass: usize,
    /// Parameters tried.
    pub knobs: BondKnobs,
    /// What came out.
    pub measured: Measured,
    /// The targets this trial aimed at (small-specimen targets in pass 2).
    pub aimed: Targets,
    /// Wall time (s).
    pub wall_s: f64,
}

/// A calibration job.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// The full-size test (its bond parameters are the starting guess).
    pub test: CylinderTest,
    /// Targets for the full-size test.
    pub targets: Targets,
    /// Tolerances.
    pub tolerances: Tolerances,
    /// Small specimen height (m).
    pub calibration_height_m: f64,
    /// Small specimen radius (m).
    pub calibration_radius_m: f64,
    /// Largest number of small-specimen trials per pass.
    pub max_trials_per_pass: usize,
    /// Largest number of passes (each ends with a full-size run that re-measures the
    /// size effect).
    pub max_passes: usize,
}

impl Calibration {
    /// Every problem of the inputs, each naming its field and value: targets in range
    /// (strength, modulus, strain at peak > 0; ν in (0, 0.5)), tolerances > 0, trial and
    /// pass counts ≥ 1, a small specimen of positive size, and the test itself.
    pub fn validate(&self) -> Vec<crate::Problem> {
        let mut e = Vec::new();
        let t = &self.targets;
        if *t == Targets::default() {
            e.push(crate::Problem::new(
                "targets",
                "none",
                "give at least one target",
            ));
        }
        for (path, v) in [
            ("targets.strength_pa", t.strength_pa),
            ("targets.young_modulus_pa", t.young_modulus_pa),
            ("targets.strain_at_peak", t.strain_at_peak),
        ] {
            if let Some(v) = v {
                crate::check_positive(&mut e, path, v);
            }
        }
        if let Some(nu) = t.poisson_ratio
            && !(nu.is_finite() && nu > 0.0 && nu < 0.5)
        {
            e.push(crate::Problem::new(
                "targets.poisson_ratio",
                nu,
                "must be in (0, 0.5)",
            ));
        }
        let tol = &self.tolerances;
        for (path, v) in [
            ("tolerances.strength", tol.strength),
            ("tolerances.young_modulus", tol.young_modulus),
            ("tolerances.poisson_ratio", tol.poisson_ratio),
            ("tolerances.strain_at_peak", tol.strain_at_peak),
        ] {
            crate::check_positive(&mut e, path, v);
        }
        crate::check_positive(&mut e, "calibration_height_m", self.calibration_height_m);
        crate::check_positive(&mut e, "calibration_radius_m", self.calibration_radius_m);
        for (path, v) in [
            ("max_trials_per_pass", self.max_trials_per_pass),
            ("max_passes", self.max_passes),
        ] {
            if v == 0 {
                e.push(crate::Problem::new(path, v, "must be at least 1"));
            }
        }
        if let Err(DembondError::Invalid(ps)) = self.test.validate() {
            e.extend(ps.into_iter().map(|mut p| {
                p.path = format!("test.{}", p.path);
                p
            }));
        }
        e
    }
}

/// The targets a trial log in `dir` belongs to (`targets.json` beside `trials.jsonl`).
pub const TARGETS_FILE: &str = "targets.json";

/// The result.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// Every trial.
    pub trials: Vec<Trial>,
    /// Final parameters.
    pub knobs: BondKnobs,
    /// The verification run (full size).
    pub verification: Measured,
    /// Whether the verification meets every target within tolerance.
    pub converged: bool,
    /// The final bond block as a scene snippet.
    pub scene_snippet: String,
    /// Total wall time (s).
    pub wall_s: f64,
}

fn knobs_of(t: &CylinderTest) -> BondKnobs {
    BondKnobs {
        modulus_pa: t.bond.modulus_pa,
        particle_modulus_pa: t.particle.young_modulus_pa,
        stiffness_ratio: t.bond.stiffness_ratio,
        tensile_strength_pa: t.bond.tensile_strength_pa,
        shear_strength_pa: t.bond.shear_strength_pa,
    }
}

fn with_knobs(t: &CylinderTest, k: &BondKnobs) -> CylinderTest {
    let mut t = t.clone();
    t.bond.modulus_pa = k.modulus_pa;
    t.particle.young_modulus_pa = k.particle_modulus_pa;
    t.bond.stiffness_ratio = k.stiffness_ratio;
    t.bond.tensile_strength_pa = k.tensile_strength_pa;
    t.bond.shear_strength_pa = k.shear_strength_pa;
    t
}

/// Whether `m` meets every target within tolerance.
pub fn meets(m: &Measured, t: &Targets, tol: &Tolerances) -> bool {
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs();
    t.strength_pa
        .is_none_or(|v| rel(m.strength_pa, v) <= tol.strength)
        && t.young_modulus_pa
            .is_none_or(|v| rel(m.young_modulus_pa, v) <= tol.young_modulus)
        && t.strain_at_peak
            .is_none_or(|v| rel(m.strain_at_peak, v) <= tol.strain_at_peak)
        && t.poisson_ratio
            .is_none_or(|v| (m.poisson_ratio - v).abs() <= tol.poisson_ratio)
}

/// The next parameters from the last trial (and the one before, for the secant on ν).
pub fn next_knobs(last: &Trial, prev: Option<&Trial>, t: &Targets) -> BondKnobs {
    let mut k = last.knobs;
    let m = &last.measured;
    if let Some(s) = t.strength_pa
        && m.strength_pa > 0.0
    {
        let f = (s / m.strength_pa).clamp(0.25, 4.0);
        k.tensile_strength_pa *= f;
        k.shear_strength_pa *= f;
    }
    let stiffen = if let Some(e) = t.young_modulus_pa
        && m.young_modulus_pa > 0.0
    {
        (e / m.young_modulus_pa).clamp(0.25, 4.0)
    } else if let Some(eps) = t.strain_at_peak
        && m.strain_at_peak > 0.0
    {
        (m.strain_at_peak / eps).clamp(0.25, 4.0)
    } else {
        1.0
    };
    k.modulus_pa *= stiffen;
    k.particle_modulus_pa *= stiffen;
    if let Some(nu) = t.poisson_ratio {
        let r = last.knobs.stiffness_ratio;
        let secant = prev.and_then(|p| {
            let dr = r - p.knobs.stiffness_ratio;
            let dnu = m.poisson_ratio - p.measured.poisson_ratio;
            (dr.abs() > 1e-6 && dnu.abs() > 1e-4).then(|| r + (nu - m.poisson_ratio) * dr / dnu)
        });
        let guess = secant.unwrap_or_else(|| {
            if nu > 0.0 && m.poisson_ratio > 0.0 {
                r * (m.poisson_ratio / nu)
            } else {
                r
            }
        });
        k.stiffness_ratio = guess.clamp(0.05, 2.0);
    }
    k
}

fn run_trial(t: &CylinderTest, stop: &crate::lab::StopFlag) -> Result<(Measured, f64)> {
    let t0 = Instant::now();
    let s = cylinder::make_specimen(t)?;
    let out = cylinder::run(t, &s, &mut stop.clone())?;
    Ok((Measured::of(&out.summary), t0.elapsed().as_secs_f64()))
}

/// Runs (or continues) a calibration in `dir`; `progress` is told about each trial.
pub fn calibrate(
    c: &Calibration,
    dir: &Path,
    progress: &mut dyn FnMut(&Trial),
    stop: &crate::lab::StopFlag,
) -> Result<Report> {
    let problems = c.validate();
    if !problems.is_empty() {
        return Err(DembondError::Invalid(problems));
    }
    std::fs::create_dir_all(dir).map_err(|source| DembondError::Io {
        context: format!("creating {}", dir.display()),
        source,
    })?;
    let log_path = dir.join("trials.jsonl");
    // A trial log belongs to one set of targets: continuing it towards others would
    // aim trial 2 at numbers trial 1 never knew.
    let targets_path = dir.join(TARGETS_FILE);
    let asked = serde_json::to_value(c.targets)
        .map_err(|e| DembondError::Other(format!("{TARGETS_FILE}: {e}")))?;
    match std::fs::read_to_string(&targets_path) {
        Ok(text) => {
            let logged: serde_json::Value = serde_json::from_str(&text)
                .map_err(|e| DembondError::Other(format!("{}: {e}", targets_path.display())))?;
            if logged != asked {
                return Err(DembondError::Invalid(vec![crate::Problem::new(
                    "targets",
                    asked,
                    &format!(
                        "the trial log in {} belongs to the targets {logged}: continue it \
                         with those, or calibrate to these in another folder",
                        dir.display()
                    ),
                )]));
            }
        }
        Err(_) if log_path.exists() => {
            return Err(DembondError::Invalid(vec![crate::Problem::new(
                "targets",
                asked,
                &format!(
                    "{} has a trial log without {TARGETS_FILE}: its targets are unknown; \
                     calibrate in another folder",
                    dir.display()
                ),
            )]));
        }
        Err(_) => write_json(&targets_path, &c.targets).map_err(|source| DembondError::Io {
            context: format!("writing {}", targets_path.display()),
            source,
        })?,
    }
    let mut trials = read_trials(&log_path)?;
    let t_start = Instant::now();
    let mut small = c.test.clone();
    small.specimen_height_m = c.calibration_height_m;
    small.specimen_radius_m = c.calibration_radius_m;
    let mut aimed = c.targets;
    let mut knobs = trials.last().map_or_else(|| knobs_of(&c.test), |t| t.knobs);
    let mut record = |trials: &mut Vec<Trial>, tr: Trial| -> Result<()> {
        append_trial(&log_path, &tr)?;
        progress(&tr);
        trials.push(tr);
        Ok(())
    };
    for pass in 1..=c.max_passes.max(1) {
        // From pass 2 on, aim the small specimen at the targets corrected by the size
        // effect measured in the previous pass (its last small trial and its full run).
        if pass >= 2 {
            let full = trials
                .iter()
                .rev()
                .find(|t| t.specimen == "full" && t.pass == pass - 1);
            let small_last = trials
                .iter()
                .rev()
                .find(|t| t.specimen == "small" && t.pass == pass - 1);
            if let (Some(f), Some(s)) = (full, small_last) {
                if meets(&f.measured, &c.targets, &c.tolerances) {
                    break;
                }
                let ratio = |a: f64, b: f64| if a > 0.0 && b > 0.0 { b / a } else { 1.0 };
                let m_s = &s.measured;
                let m_f = &f.measured;
                aimed = Targets {
                    strength_pa: c
                        .targets
                        .strength_pa
                        .map(|v| v * ratio(m_f.strength_pa, m_s.strength_pa)),
                    young_modulus_pa: c
                        .targets
                        .young_modulus_pa
                        .map(|v| v * ratio(m_f.young_modulus_pa, m_s.young_modulus_pa)),
                    poisson_ratio: c
                        .targets
                        .poisson_ratio
                        .map(|v| v + (m_s.poisson_ratio - m_f.poisson_ratio)),
                    strain_at_peak: c
                        .targets
                        .strain_at_peak
                        .map(|v| v * ratio(m_f.strain_at_peak, m_s.strain_at_peak)),
                };
                knobs = f.knobs;
            }
        }
        if trials
            .iter()
            .any(|t| t.pass == pass && t.specimen == "full")
        {
            continue; // this pass was finished before a restart
        }
        let done_in_pass = trials
            .iter()
            .filter(|t| t.pass == pass && t.specimen == "small")
            .count();
        for _ in done_in_pass..c.max_trials_per_pass {
            if stop.requested() {
                return Err(DembondError::Interrupted(
                    "calibration: run it again in the same folder to continue".into(),
                ));
            }
            let (m, wall) = run_trial(&with_knobs(&small, &knobs), stop)?;
            let tr = Trial {
                index: trials.len() + 1,
                specimen: "small".into(),
                pass,
                knobs,
                measured: m,
                aimed,
                wall_s: wall,
            };
            let ok = meets(&m, &aimed, &c.tolerances);
            let prev = trials
                .iter()
                .rev()
                .find(|t| t.specimen == "small" && t.pass == pass)
                .cloned();
            record(&mut trials, tr.clone())?;
            if ok {
                break;
            }
            knobs = next_knobs(&tr, prev.as_ref(), &aimed);
        }
        if let Some(best) = trials
            .iter()
            .rev()
            .find(|t| t.specimen == "small" && t.pass == pass)
            && meets(&best.measured, &aimed, &c.tolerances)
        {
            knobs = best.knobs;
        }
        let (m, wall) = run_trial(&with_knobs(&c.test, &knobs), stop)?;
        let index = trials.len() + 1;
        record(
            &mut trials,
            Trial {
                index,
                specimen: "full".into(),
                pass,
                knobs,
                measured: m,
                aimed: c.targets,
                wall_s: wall,
            },
        )?;
    }
    let last_full = trials
        .iter()
        .rev()
        .find(|t| t.specimen == "full")
        .cloned()
        .unwrap();
    let k = last_full.knobs;
    let snippet = format!(
        "materials: [(name: \"concrete\", density_kg_m3: {}, young_modulus_pa: {:.4e}, poisson_ratio: {})],\nbond: (modulus_pa: {:.4e}, stiffness_ratio: {:.4}, tensile_strength_pa: {:.4e}, shear_strength_pa: {:.4e}, radius_multiplier: {}, max_gap_m: {:e}),",
        c.test.particle.density_kg_m3,
        k.particle_modulus_pa,
        c.test.particle.poisson_ratio,
        k.modulus_pa,
        k.stiffness_ratio,
        k.tensile_strength_pa,
        k.shear_strength_pa,
        c.test.bond.radius_multiplier,
        c.test.bond.max_gap_m
    );
    let report = Report {
        converged: meets(&last_full.measured, &c.targets, &c.tolerances),
        trials,
        knobs: k,
        verification: last_full.measured,
        scene_snippet: snippet,
        wall_s: t_start.elapsed().as_secs_f64(),
    };
    let p = dir.join("report.json");
    write_json(&p, &report).map_err(|source| DembondError::Io {
        context: format!("writing {}", p.display()),
        source,
    })?;
    Ok(report)
}

fn read_trials(path: &PathBuf) -> Result<Vec<Trial>> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        // A line cut by a kill is the last one: skip it, the trial is run again.
        match serde_json::from_str::<Trial>(line) {
            Ok(t) => out.push(t),
            Err(e) if k + 1 == text.lines().count() => {
                eprintln!(
                    "calibration: ignoring a torn last trial in {}: {e}",
                    path.display()
                )
            }
            Err(e) => {
                return Err(DembondError::Other(format!(
                    "{}:{}: {e}",
                    path.display(),
                    k + 1
                )));
            }
        }
    }
    Ok(out)
}

fn append_trial(path: &PathBuf, t: &Trial) -> Result<()> {
    let line = serde_json::to_string(t).map_err(|e| DembondError::Other(e.to_string()))? + "\n";
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|source| DembondError::Io {
            context: format!("opening {}", path.display()),
            source,
        })?;
    f.write_all(line.as_bytes())
        .and_then(|_| f.sync_data())
        .map_err(|source| DembondError::Io {
            context: format!("writing {}", path.display()),
            source,
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trial(k: BondKnobs, m: Measured) -> Trial {
        Trial {
            index: 1,
            specimen: "small".into(),
            pass: 1,
            knobs: k,
            measured: m,
            aimed: Targets::default(),
            wall_s: 0.0,
        }
    }

    const K: BondKnobs = BondKnobs {
        modulus_pa: 320e9,
        particle_modulus_pa: 17e9,
        stiffness_ratio: 0.7,
        tensile_strength_pa: 0.5e9,
        shear_strength_pa: 0.25e9,
    };

    #[test]
    fn strength_and_strain_targets_scale_strengths_and_modulus() {
        let m = Measured {
            strength_pa: 60e6,
            young_modulus_pa: 10e9,
            poisson_ratio: 0.1,
            strain_at_peak: 0.004,
        };
        let t = Targets {
            strength_pa: Some(30e6),
            strain_at_peak: Some(0.002),
            ..Default::default()
        };
        let k = next_knobs(&trial(K, m), None, &t);
        assert!((k.tensile_strength_pa - 0.25e9).abs() < 1.0);
        assert!((k.shear_strength_pa - 0.125e9).abs() < 1.0);
        // Strain at peak too large → stiffer bonds: G_b × 0.004 / 0.002.
        assert!((k.modulus_pa - 640e9).abs() < 1.0);
        assert!((k.particle_modulus_pa - 34e9).abs() < 1.0);
        assert_eq!(k.stiffness_ratio, 0.7);
    }

    #[test]
    fn poisson_target_moves_the_stiffness_ratio_by_secant() {
        let t = Targets {
            poisson_ratio: Some(0.15),
            ..Default::default()
        };
        let m1 = Measured {
            poisson_ratio: 0.10,
            ..Default::default()
        };
        // ν too small → less shear stiffness (ν falls as k̄s/k̄n grows).
        let k1 = next_knobs(&trial(K, m1), None, &t);
        assert!(k1.stiffness_ratio < 0.7);
        // Secant through (0.7, 0.10) and (0.5, 0.14) reaches ν = 0.15 at 0.45.
        let prev = trial(K, m1);
        let mut k2 = K;
        k2.stiffness_ratio = 0.5;
        let m2 = Measured {
            poisson_ratio: 0.14,
            ..Default::default()
        };
        let k3 = next_knobs(&trial(k2, m2), Some(&prev), &t);
        assert!((k3.stiffness_ratio - 0.45).abs() < 1e-9);
    }

    #[test]
    fn meets_uses_relative_and_absolute_tolerances() {
        let m = Measured {
            strength_pa: 47e6,
            young_modulus_pa: 17e9,
            poisson_ratio: 0.125,
            strain_at_peak: 0.0029,
        };
        let t = Targets {
            strength_pa: Some(47.56e6),
            poisson_ratio: Some(0.11),
            strain_at_peak: Some(0.0028),
            young_modulus_pa: None,
        };
        assert!(meets(&m, &t, &Tolerances::default()));
        let t2 = Targets {
            poisson_ratio: Some(0.1),
            ..t
        };
        assert!(!meets(&m, &t2, &Tolerances::default()));
    }
}
