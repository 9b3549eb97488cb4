//! The three-particle study (thesis §4.2, Fig. 13, Tables 6–7): particle strain ratio
//! Psr = εx / εz against the bond stiffness ratio k̄s/k̄n.
//!
//! Setup (`assets/three_particle.ron`): particles 0 and 1 (radius R) rest side by side
//! on a frictionless rigid plate, particle 2 sits on both, all touching and bonded
//! (three bonds), centres in the x–z plane. A rigid top plate pushes particle 2 down;
//! the run stops when the most loaded bond reaches 50 % of its strength.
//!
//! Strains (our reading of eqs. 25–26, which the thesis leaves open): εz = −Δh / h₀
//! with h the height of the top centre above the line of the bottom centres
//! (h₀ = √3 R), εx = Δs / s₀ with s the distance between the bottom centres (s₀ = 2R).
//! Both are relative displacements of particle centres, so the plates' Hertz
//! compliance does not enter.
//!
//! Closed form ([`psr_closed_form`]): a linear static analysis of the three bonds
//! (normal k̄n A, shear k̄s A, bending k̄n I with I = A R²/4, rotations free, frictionless
//! support, symmetric so particle 2 neither moves sideways nor turns). With r = k̄s/k̄n,
//! the bottom particles' spin takes up part of the top bonds' shear
//! (φ = θR = −(4r/3) s), which leaves an effective shear ratio q = 3r / (3 + 4r), and
//! minimising the elastic energy over the lateral displacement gives
//! a = √3 (1 − q) w / (9 + 3q) for a top displacement w, hence
//! Psr = (a / R) / (w / (√3 R)) = 3 (1 − q) / (9 + 3q) = (1 − q) / (3 + q).

use crate::error::Result;
use crate::scene;
use serde::Serialize;
use std::path::Path;

/// The thesis's Table 7: (k̄s/k̄n, εx, εz, Psr).
pub const THESIS_TABLE_7: [(f64, f64, f64, f64); 5] = [
    (0.5, 8.34e-5, 2.73e-4, 0.30),
    (0.6, 1.20e-4, 2.84e-4, 0.42),
    (0.7, 1.64e-4, 2.93e-4, 0.55),
    (0.8, 2.14e-4, 3.07e-4, 0.69),
    (0.9, 3.01e-4, 3.62e-4, 0.82),
];

/// Psr of the linear static three-bond model for k̄s/k̄n = `r` (module docs).
pub fn psr_closed_form(r: f64) -> f64 {
    let q = 3.0 * r / (3.0 + 4.0 * r);
    (1.0 - q) / (3.0 + q)
}

/// One measured point.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct PsrPoint {
    /// k̄s/k̄n.
    pub stiffness_ratio: f64,
    /// Lateral strain εx.
    pub eps_x: f64,
    /// Axial strain εz.
    pub eps_z: f64,
    /// εx / εz.
    pub psr: f64,
    /// [`psr_closed_form`].
    pub psr_closed_form: f64,
    /// Largest bond stress ratio when read.
    pub bond_stress_ratio: f64,
    /// Steps run.
    pub steps: u64,
}

/// Runs `scene_path` (normally `assets/three_particle.ron`) with k̄s/k̄n = `ratio` and
/// measures Psr when the stop condition is met.
pub fn run(scene_path: &Path, ratio: f64, out_dir: Option<&Path>) -> Result<PsrPoint> {
    let run = scene::run_scene_file_world(
        scene_path,
        out_dir,
        &[("bond.stiffness_ratio".into(), ratio.to_string())],
    )?;
    let w = &run.world;
    let x = &w.state().position;
    let x0 = &w.state().initial_position;
    let s = |p: &[crate::engine::state::Vec3]| (p[1] - p[0]).norm();
    let h = |p: &[crate::engine::state::Vec3]| p[2].z - 0.5 * (p[0].z + p[1].z);
    let eps_x = (s(x) - s(x0)) / s(x0);
    let eps_z = -(h(x) - h(x0)) / h(x0);
    Ok(PsrPoint {
        stiffness_ratio: ratio,
        eps_x,
        eps_z,
        psr: eps_x / eps_z,
        psr_closed_form: psr_closed_form(ratio),
        bond_stress_ratio: run.report.max_bond_stress_ratio,
        steps: run.report.steps,
    })
}

/// The whole table, ours beside the thesis's, as Markdown.
pub fn table(scene_path: &Path) -> Result<(Vec<PsrPoint>, String)> {
    let mut pts = Vec::new();
    let mut md = String::from(
        "| k̄s/k̄n | εx (ours) | εz (ours) | Psr (ours) | Psr (closed form) | εx (thesis) | εz (thesis) | Psr (thesis) |\n|---|---|---|---|---|---|---|---|\n",
    );
    for &(ratio, tx, tz, tp) in &THESIS_TABLE_7 {
        let p = run(scene_path, ratio, None)?;
        md.push_str(&format!(
            "| {ratio} | {:.3e} | {:.3e} | {:.4} | {:.4} | {tx:.2e} | {tz:.2e} | {tp:.2} |\n",
            p.eps_x, p.eps_z, p.psr, p.psr_closed_form
        ));
        pts.push(p);
    }
    Ok((pts, md))
}
