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
//! A tensile-strength target (`Targets::tensile_strength_pa`) adds a Brazilian test
//! to every trial (`Calibration::tensile_test`, the full-size disc; the small trials
//! use a disc scaled with the small cylinder). σ̄c and c̄ then move apart: the two
//! strengths are solved for together by Broyden's method on their logarithms,
//! ln(UCS, BTS) as a function of ln(c̄, σ̄c), starting from the Jacobian
//! [[½, ½], [0, 1]] (the uniaxial strength set by both bond strengths, the splitting
//! strength by σ̄c alone: a disc that splits opens its bonds in tension) and updated
//! after each trial of the pass (`strength_step`). The ratio UCS/BTS is only
//! reachable with a bond that can split a disc at all: with the thesis's bond
//! (φ̄ = 0) the disc crushes at its loading points and its peak follows c̄, not σ̄c
//! (docs/lab.md); a friction angle φ̄ (`--bond-friction-deg`) is the user's choice
//! that makes it reachable.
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
    /// Brazilian (splitting) tensile strength σt = 2P/(πDt) (Pa); needs
    /// [`Calibration::tensile_test`].
    #[serde(default)]
    pub tensile_strength_pa: Option<f64>,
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
    /// Relative tolerance on the Brazilian tensile strength.
    #[serde(default = "default_tensile_tolerance")]
    pub tensile_strength: f64,
}

fn default_tensile_tolerance() -> f64 {
    0.05
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances {
            strength: 0.05,
            young_modulus: 0.10,
            poisson_ratio: 0.02,
            strain_at_peak: 0.10,
            tensile_strength: default_tensile_tolerance(),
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
    /// Brazilian tensile strength (Pa), when the trial ran the disc.
    #[serde(default)]
    pub tensile_strength_pa: Option<f64>,
    /// The disc's share of broken bonds within two particle diameters of a plate: a
    /// split puts few there (11 % on the 50 mm disc), crushing at the loading points
    /// most (85–96 %, docs/lab.md).
    #[serde(default)]
    pub tensile_near_plates_fraction: Option<f64>,
    /// The cylinder's top and bottom plate stresses apart, rms over the loading
    /// branch ([`Summary::plate_force_imbalance_rms`]): above 0.1 the trial was not
    /// quasi-static and calibrates a dynamic response.
    #[serde(default)]
    pub plate_force_imbalance_rms: f64,
    /// The same for the disc.
    #[serde(default)]
    pub tensile_plate_force_imbalance_rms: Option<f64>,
}

/// Plates further apart than this (rms) mark a trial as not quasi-static, as
/// `dembond cylinder` warns.
pub const QUASI_STATIC_IMBALANCE: f64 = 0.1;

impl Measured {
    /// Whether both tests of the trial were quasi-static (plates within
    /// [`QUASI_STATIC_IMBALANCE`] rms).
    pub fn quasi_static(&self) -> bool {
        self.plate_force_imbalance_rms <= QUASI_STATIC_IMBALANCE
            && self
                .tensile_plate_force_imbalance_rms
                .is_none_or(|v| v <= QUASI_STATIC_IMBALANCE)
    }
}

impl Measured {
    fn of(s: &Summary) -> Self {
        Measured {
            strength_pa: s.peak_stress_pa,
            young_modulus_pa: s.young_modulus_pa,
            poisson_ratio: s.poisson_ratio_surface,
            strain_at_peak: s.strain_at_peak,
            tensile_strength_pa: None,
            tensile_near_plates_fraction: None,
            plate_force_imbalance_rms: s.plate_force_imbalance_rms,
            tensile_plate_force_imbalance_rms: None,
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
    /// The full-size Brazilian test run beside the cylinder when there is a tensile
    /// target (its bonds and particles are replaced by each trial's; the small trials
    /// scale its diameter and thickness by `calibration_radius_m` / the test's radius).
    #[serde(default)]
    pub tensile_test: Option<CylinderTest>,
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
        if let Some(v) = t.tensile_strength_pa {
            crate::check_positive(&mut e, "targets.tensile_strength_pa", v);
        }
        crate::check_positive(&mut e, "tolerances.tensile_strength", tol.tensile_strength);
        match (&self.tensile_test, t.tensile_strength_pa) {
            (None, Some(_)) => e.push(crate::Problem::new(
                "tensile_test",
                "none",
                "a tensile-strength target needs the Brazilian test that measures it",
            )),
            (Some(d), _) => {
                if d.loading != cylinder::Loading::Brazilian {
                    e.push(crate::Problem::new(
                        "tensile_test.loading",
                        format!("{:?}", d.loading),
                        "must be Brazilian",
                    ));
                }
                if let Err(DembondError::Invalid(ps)) = d.validate() {
                    e.extend(ps.into_iter().map(|mut p| {
                        p.path = format!("tensile_test.{}", p.path);
                        p
                    }));
                }
            }
            (None, None) => {}
        }
        e
    }

    /// The Brazilian disc of the small trials: the full-size disc scaled by the small
    /// cylinder's radius over the full one's.
    fn small_tensile_test(&self) -> Option<CylinderTest> {
        self.tensile_test.as_ref().map(|d| {
            let f = self.calibration_radius_m / self.test.specimen_radius_m;
            let mut d = d.clone();
            d.specimen_radius_m *= f;
            d.specimen_height_m *= f;
            d
        })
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

fn with_knobs_opt(t: &Option<CylinderTest>, k: &BondKnobs) -> Option<CylinderTest> {
    t.as_ref().map(|t| with_knobs(t, k))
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
        && t.tensile_strength_pa.is_none_or(|v| {
            m.tensile_strength_pa
                .is_some_and(|m| rel(m, v) <= tol.tensile_strength)
        })
}

/// The Jacobian of ln(UCS, BTS) over ln(c̄, σ̄c) assumed before a pass has two
/// comparable trials: the uniaxial strength scales with both bond strengths (scaling
/// both by f scales it by f), a quarter of it through σ̄c; the splitting strength
/// with σ̄c alone. Measured on the default specimen with φ̄ = 50°, β̄ = 0: halving
/// σ̄c from 150 to 75 MPa at c̄ = 324 MPa took the UCS from 170.43 to 145.84 MPa
/// (exponent 0.22) and the disc's σt from 34.46 to 17.91 MPa (0.94).
pub const STRENGTH_JACOBIAN_START: [[f64; 2]; 2] = [[0.75, 0.25], [0.0, 1.0]];

/// The next bond strengths (c̄, σ̄c) for compressive and tensile targets together:
/// one step of Broyden's method on the logarithms, the Jacobian started at
/// [`STRENGTH_JACOBIAN_START`] and updated by each consecutive pair of `history`
/// (this pass's trials, oldest first; the last is the one stepped from) whose other
/// parameters (G_b, E, k̄s/k̄n) are the same within 1 %: a change of k̄s/k̄n moves
/// both strengths too (k̄s/k̄n 0.21 → 0.08 took the UCS from 41.4 to 31.4 MPa), and
/// learning it as an effect of the bond strengths sent σ̄c down fourfold in the
/// first calibration. Each bond strength moves by a factor in [¼, 4]; a
/// near-singular Jacobian (the disc's peak not following σ̄c, as when it crushes)
/// falls back to scaling both by the compressive ratio.
pub fn strength_step(history: &[&Trial], target_ucs_pa: f64, target_bts_pa: f64) -> (f64, f64) {
    let ln_x = |t: &Trial| {
        [
            t.knobs.shear_strength_pa.ln(),
            t.knobs.tensile_strength_pa.ln(),
        ]
    };
    let ln_y = |t: &Trial| {
        let bts = t.measured.tensile_strength_pa.unwrap_or(f64::NAN);
        [t.measured.strength_pa.ln(), bts.ln()]
    };
    let mut j = STRENGTH_JACOBIAN_START;
    let same = |a: f64, b: f64| (a - b).abs() <= 0.01 * a.abs().max(b.abs());
    for w in history.windows(2) {
        let (k0, k1) = (&w[0].knobs, &w[1].knobs);
        if !(same(k0.modulus_pa, k1.modulus_pa)
            && same(k0.particle_modulus_pa, k1.particle_modulus_pa)
            && same(k0.stiffness_ratio, k1.stiffness_ratio))
        {
            continue;
        }
        let (x0, x1, y0, y1) = (ln_x(w[0]), ln_x(w[1]), ln_y(w[0]), ln_y(w[1]));
        let dx = [x1[0] - x0[0], x1[1] - x0[1]];
        let dy = [y1[0] - y0[0], y1[1] - y0[1]];
        let dxx = dx[0] * dx[0] + dx[1] * dx[1];
        if !(dxx > 1e-12 && dy.iter().all(|v| v.is_finite())) {
            continue;
        }
        for (r, row) in j.iter_mut().enumerate() {
            let miss = dy[r] - (row[0] * dx[0] + row[1] * dx[1]);
            row[0] += miss * dx[0] / dxx;
            row[1] += miss * dx[1] / dxx;
        }
    }
    let last = history.last().expect("a trial to step from");
    let (x, y) = (ln_x(last), ln_y(last));
    let r = [target_ucs_pa.ln() - y[0], target_bts_pa.ln() - y[1]];
    let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
    let lim = 4f64.ln();
    let dx = if det.abs() > 0.05 && r.iter().all(|v| v.is_finite()) {
        [
            ((j[1][1] * r[0] - j[0][1] * r[1]) / det).clamp(-lim, lim),
            ((j[0][0] * r[1] - j[1][0] * r[0]) / det).clamp(-lim, lim),
        ]
    } else {
        let f = r[0].clamp(-lim, lim);
        let f = if f.is_finite() { f } else { 0.0 };
        [f, f]
    };
    ((x[0] + dx[0]).exp(), (x[1] + dx[1]).exp())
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

/// The next parameters from this pass's trials (oldest first): [`next_knobs`] from
/// the last two; with a tensile target the bond strengths from [`strength_step`]
/// (both targets) or σ̄c scaled by the tensile ratio (no compressive target); k̄s/k̄n
/// from [`bracketed_stiffness_ratio`] once trials lie on both sides of the Poisson
/// target.
pub fn next_knobs_of_pass(history: &[&Trial], t: &Targets) -> BondKnobs {
    let mut k = next_knobs_strengths(history, t);
    if let Some(nu) = t.poisson_ratio
        && let Some(r) = bracketed_stiffness_ratio(history, nu)
    {
        k.stiffness_ratio = r;
    }
    k
}

/// k̄s/k̄n for the Poisson target `nu` interpolated between the two trials of
/// `history` closest to it on either side (ν above and below), as strong as the last
/// within 20 % and with k̄s/k̄n 1 % apart or more, when there are such:
/// ν(k̄s/k̄n) is convex (0.31, 0.16, 0.14 at 0.05, 0.21, 0.30 in the first
/// calibration with a tensile target), so the secant through the last two trials
/// overshoots where the bracket does not.
pub fn bracketed_stiffness_ratio(history: &[&Trial], nu: f64) -> Option<f64> {
    // Only trials as strong as the last, within 20 %: ν depends on the strengths too
    // (the first trial of a calibration from 146 MPa down to 40 had ν 0.21, the later
    // ones 0.12 at the same k̄s/k̄n).
    let last = history.last()?.measured.strength_pa;
    let closest = |above: bool| {
        history
            .iter()
            .filter(|t| {
                let m = t.measured.poisson_ratio;
                let s = t.measured.strength_pa;
                m.is_finite()
                    && (s - last).abs() <= 0.2 * last.abs()
                    && if above { m >= nu } else { m < nu }
            })
            .min_by(|a, b| {
                let d = |t: &&&Trial| (t.measured.poisson_ratio - nu).abs();
                d(a).total_cmp(&d(b))
            })
    };
    let (a, b) = (closest(true)?, closest(false)?);
    let (na, nb) = (a.measured.poisson_ratio, b.measured.poisson_ratio);
    let (ra, rb) = (a.knobs.stiffness_ratio, b.knobs.stiffness_ratio);
    (na - nb > 1e-6 && (ra - rb).abs() > 0.01 * ra.max(rb))
        .then(|| (rb + (nu - nb) * (ra - rb) / (na - nb)).clamp(0.05, 2.0))
}

/// [`next_knobs`] from the last two trials of `history`, with the bond strengths of
/// a tensile target.
fn next_knobs_strengths(history: &[&Trial], t: &Targets) -> BondKnobs {
    let last = history.last().expect("a trial to step from");
    let prev = history.len().checked_sub(2).map(|i| history[i]);
    let Some(bts) = t.tensile_strength_pa else {
        return next_knobs(last, prev, t);
    };
    let mut k = next_knobs(
        last,
        prev,
        &Targets {
            strength_pa: None,
            ..*t
        },
    );
    if let Some(ucs) = t.strength_pa {
        (k.shear_strength_pa, k.tensile_strength_pa) = strength_step(history, ucs, bts);
    } else if let Some(m) = last.measured.tensile_strength_pa
        && m > 0.0
    {
        k.tensile_strength_pa *= (bts / m).clamp(0.25, 4.0);
    }
    k
}

/// Runs one test of a trial to its stop rule: its summary.
pub type RunTest<'a> =
    dyn FnMut(&CylinderTest, &crate::lab::StopFlag) -> Result<cylinder::Summary> + 'a;

/// A test of a trial on one world, stopped by `stop`.
pub fn run_test_here(t: &CylinderTest, stop: &crate::lab::StopFlag) -> Result<cylinder::Summary> {
    let s = cylinder::make_specimen(t)?;
    Ok(cylinder::run(t, &s, &mut stop.clone())?.summary)
}

fn run_trial(
    t: &CylinderTest,
    disc: Option<&CylinderTest>,
    stop: &crate::lab::StopFlag,
    run_test: &mut RunTest<'_>,
) -> Result<(Measured, f64)> {
    let t0 = Instant::now();
    let mut m = Measured::of(&run_test(t, stop)?);
    if let Some(d) = disc {
        let s = run_test(d, stop)?;
        m.tensile_strength_pa = Some(s.peak_stress_pa);
        m.tensile_near_plates_fraction = Some(s.broken_bonds_near_plates_fraction);
        m.tensile_plate_force_imbalance_rms = Some(s.plate_force_imbalance_rms);
    }
    Ok((m, t0.elapsed().as_secs_f64()))
}

/// Runs (or continues) a calibration in `dir`; `progress` is told about each trial.
pub fn calibrate(
    c: &Calibration,
    dir: &Path,
    progress: &mut dyn FnMut(&Trial),
    stop: &crate::lab::StopFlag,
) -> Result<Report> {
    calibrate_with(c, dir, progress, stop, &mut run_test_here)
}

/// [`calibrate`] with each test run by `run_test` (on one world, as
/// [`run_test_here`], or split over ranks).
pub fn calibrate_with(
    c: &Calibration,
    dir: &Path,
    progress: &mut dyn FnMut(&Trial),
    stop: &crate::lab::StopFlag,
    run_test: &mut RunTest<'_>,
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
            // Compared as targets, so that a log written before a target existed
            // (its file lacks the field) still matches the same targets.
            let logged: Targets = serde_json::from_str(&text)
                .map_err(|e| DembondError::Other(format!("{}: {e}", targets_path.display())))?;
            if logged != c.targets {
                let logged = serde_json::to_value(logged)
                    .map_err(|e| DembondError::Other(format!("{TARGETS_FILE}: {e}")))?;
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
    let small_disc = c.small_tensile_test();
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
                    tensile_strength_pa: c.targets.tensile_strength_pa.map(|v| {
                        v * ratio(
                            m_f.tensile_strength_pa.unwrap_or(f64::NAN),
                            m_s.tensile_strength_pa.unwrap_or(f64::NAN),
                        )
                    }),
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
            let (m, wall) = run_trial(
                &with_knobs(&small, &knobs),
                with_knobs_opt(&small_disc, &knobs).as_ref(),
                stop,
                run_test,
            )?;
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
            record(&mut trials, tr.clone())?;
            if ok {
                break;
            }
            let history: Vec<&Trial> = trials
                .iter()
                .filter(|t| t.specimen == "small" && t.pass == pass)
                .collect();
            knobs = next_knobs_of_pass(&history, &aimed);
        }
        if let Some(best) = trials
            .iter()
            .rev()
            .find(|t| t.specimen == "small" && t.pass == pass)
            && meets(&best.measured, &aimed, &c.tolerances)
        {
            knobs = best.knobs;
        }
        // A "small" specimen as large as the full one (a calibration at full size)
        // has already run these parameters: the run is deterministic, so its result
        // is the verification's.
        let same_size = small == c.test && small_disc == c.tensile_test;
        let done = trials
            .iter()
            .rev()
            .find(|t| same_size && t.specimen == "small" && t.pass == pass && t.knobs == knobs);
        let (m, wall) = match done {
            Some(t) => (t.measured, 0.0),
            None => run_trial(
                &with_knobs(&c.test, &knobs),
                with_knobs_opt(&c.tensile_test, &knobs).as_ref(),
                stop,
                run_test,
            )?,
        };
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
        "materials: [(name: \"concrete\", density_kg_m3: {}, young_modulus_pa: {:.4e}, poisson_ratio: {})],\nbond: (modulus_pa: {:.4e}, stiffness_ratio: {:.4}, tensile_strength_pa: {:.4e}, shear_strength_pa: {:.4e}, moment_factor: {}, friction_angle_deg: {}, radius_multiplier: {}, max_gap_m: {:e}),",
        c.test.particle.density_kg_m3,
        k.particle_modulus_pa,
        c.test.particle.poisson_ratio,
        k.modulus_pa,
        k.stiffness_ratio,
        k.tensile_strength_pa,
        k.shear_strength_pa,
        c.test.bond.moment_factor,
        c.test.bond.friction_angle_deg,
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
            ..Default::default()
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

    /// A closed-form material: UCS = 2e-3 c̄^0.8 σ̄c^0.25, BTS = 0.3 σ̄c^0.95 c̄^0.05
    /// (SI units), cross terms included, neither exponent pair the starting guess.
    fn power_law(k: &BondKnobs) -> Measured {
        let (c, s) = (k.shear_strength_pa, k.tensile_strength_pa);
        Measured {
            strength_pa: 2e-3 * c.powf(0.8) * s.powf(0.25),
            tensile_strength_pa: Some(0.3 * s.powf(0.95) * c.powf(0.05)),
            ..Default::default()
        }
    }

    #[test]
    fn strength_step_reaches_both_strengths_of_a_power_law_material() {
        let (ucs, bts) = (40e6, 4e6);
        let mut history: Vec<Trial> = Vec::new();
        let mut k = K;
        for _ in 0..8 {
            let mut tr = trial(k, power_law(&k));
            tr.index = history.len() + 1;
            let m = tr.measured;
            history.push(tr);
            let rel_ucs = (m.strength_pa / ucs - 1.0).abs();
            let rel_bts = (m.tensile_strength_pa.unwrap() / bts - 1.0).abs();
            if rel_ucs < 0.01 && rel_bts < 0.01 {
                break;
            }
            let refs: Vec<&Trial> = history.iter().collect();
            let targets = Targets {
                strength_pa: Some(ucs),
                tensile_strength_pa: Some(bts),
                ..Default::default()
            };
            k = next_knobs_of_pass(&refs, &targets);
        }
        let m = history.last().unwrap().measured;
        // Converged within 1 % on both, from 0.5/0.25 GPa (UCS 20×, BTS 10× too high),
        // in at most 8 trials.
        assert!((m.strength_pa / ucs - 1.0).abs() < 0.01, "{m:?}");
        assert!(
            (m.tensile_strength_pa.unwrap() / bts - 1.0).abs() < 0.01,
            "{m:?}"
        );
        assert!(history.len() <= 8, "{} trials", history.len());
    }

    #[test]
    fn a_step_moves_each_bond_strength_by_at_most_four_times() {
        let m = Measured {
            strength_pa: 4e9,
            tensile_strength_pa: Some(4e3),
            ..Default::default()
        };
        let (c, s) = strength_step(&[&trial(K, m)], 40e6, 4e6);
        assert!((c / K.shear_strength_pa - 0.25).abs() < 1e-12, "{c}");
        assert!((s / K.tensile_strength_pa - 4.0).abs() < 1e-12, "{s}");
    }

    #[test]
    fn a_tensile_target_alone_moves_only_the_tensile_strength() {
        let m = Measured {
            strength_pa: 60e6,
            tensile_strength_pa: Some(8e6),
            ..Default::default()
        };
        let t = Targets {
            tensile_strength_pa: Some(4e6),
            ..Default::default()
        };
        let k = next_knobs_of_pass(&[&trial(K, m)], &t);
        assert_eq!(k.shear_strength_pa, K.shear_strength_pa);
        assert!((k.tensile_strength_pa - 0.25e9).abs() < 1.0);
        // Without a Brazilian result a tensile target is not met.
        let no_disc = Measured {
            tensile_strength_pa: None,
            ..m
        };
        assert!(!meets(&no_disc, &t, &Tolerances::default()));
    }

    #[test]
    fn a_tensile_target_needs_a_brazilian_test() {
        let test = CylinderTest::preset("quick").unwrap();
        let mut c = Calibration {
            test: test.clone(),
            targets: Targets {
                tensile_strength_pa: Some(4e6),
                ..Default::default()
            },
            tolerances: Tolerances::default(),
            calibration_height_m: 40e-3,
            calibration_radius_m: 12.5e-3,
            max_trials_per_pass: 4,
            max_passes: 1,
            tensile_test: None,
        };
        let paths =
            |c: &Calibration| -> Vec<String> { c.validate().into_iter().map(|p| p.path).collect() };
        assert_eq!(paths(&c), ["tensile_test"]);
        // A cylinder in its place is refused by its loading.
        c.tensile_test = Some(test.clone());
        assert_eq!(paths(&c), ["tensile_test.loading"]);
        c.tensile_test = Some(test.brazilian(25e-3, 12.5e-3));
        assert!(paths(&c).is_empty());
        // The small trials' disc is the full one scaled by the small cylinder's
        // radius over the full one's (12.5 / 12.5 here: the same disc).
        assert_eq!(c.small_tensile_test(), c.tensile_test);
        c.calibration_radius_m = 6.25e-3;
        let small = c.small_tensile_test().unwrap();
        assert_eq!(small.specimen_radius_m, 6.25e-3);
        assert_eq!(small.specimen_height_m, 6.25e-3);
    }

    #[test]
    fn the_poisson_bracket_interpolates_between_comparable_trials() {
        let at = |ratio: f64, strength: f64, nu: f64| {
            let mut k = K;
            k.stiffness_ratio = ratio;
            trial(
                k,
                Measured {
                    strength_pa: strength,
                    poisson_ratio: nu,
                    ..Default::default()
                },
            )
        };
        // ν = 0.31 at 0.05 and 0.16 at 0.21: 0.2 lies at 0.05 + 0.11/0.15 × 0.16.
        let (a, b) = (at(0.05, 40e6, 0.31), at(0.21, 41e6, 0.16));
        let r = bracketed_stiffness_ratio(&[&a, &b], 0.2).unwrap();
        assert!((r - (0.05 + 0.11 / 0.15 * 0.16)).abs() < 1e-12, "{r}");
        // A trial three times as strong is no bracket for one at 40 MPa.
        let strong = at(0.4, 146e6, 0.21);
        assert_eq!(bracketed_stiffness_ratio(&[&strong, &b], 0.2), None);
        // Nor are two trials at the same k̄s/k̄n.
        let (c, d) = (at(0.4, 40e6, 0.21), at(0.4, 40e6, 0.12));
        assert_eq!(bracketed_stiffness_ratio(&[&c, &d], 0.2), None);
    }

    #[test]
    fn meets_uses_relative_and_absolute_tolerances() {
        let m = Measured {
            strength_pa: 47e6,
            young_modulus_pa: 17e9,
            poisson_ratio: 0.125,
            strain_at_peak: 0.0029,
            ..Default::default()
        };
        let t = Targets {
            strength_pa: Some(47.56e6),
            poisson_ratio: Some(0.11),
            strain_at_peak: Some(0.0028),
            young_modulus_pa: None,
            tensile_strength_pa: None,
        };
        assert!(meets(&m, &t, &Tolerances::default()));
        let t2 = Targets {
            poisson_ratio: Some(0.1),
            ..t
        };
        assert!(!meets(&m, &t2, &Tolerances::default()));
    }
}
