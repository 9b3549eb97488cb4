//! Thesis Table 7 (three particles): Psr = εx/εz against k̄s/k̄n.
//!
//! Asserted against the closed form of the linear static three-bond model
//! (`experiments::three_particle::psr_closed_form`) within 1.5 %: the run is
//! quasi-static (the top plate travels ~0.5 mm in ~1.7e5 steps, local damping 0.2) and
//! the remaining difference is the Hertz contacts acting beside the bonds (≈0.3 % of
//! the bond stiffness at these overlaps) and the geometry change at εz ≈ 5e-3. The
//! thesis's values are printed beside ours, not asserted: see docs/three-particle.md
//! for why they cannot agree.

use dembond::lab::three_particle::{self, THESIS_TABLE_7, psr_closed_form};
use std::path::Path;

#[test]
fn three_particle_psr_matches_the_closed_form() {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/three_particle.ron");
    let (pts, md) = three_particle::table(&scene).unwrap();
    println!("{md}");
    assert_eq!(pts.len(), THESIS_TABLE_7.len());
    for p in &pts {
        let cf = psr_closed_form(p.stiffness_ratio);
        assert!(
            (p.psr - cf).abs() < 0.015 * cf,
            "k̄s/k̄n {}: Psr {} vs closed form {cf}",
            p.stiffness_ratio,
            p.psr
        );
        // Read at 50 % of the bond strength, as the thesis did.
        assert!(
            (p.bond_stress_ratio - 0.5).abs() < 1e-3,
            "{}",
            p.bond_stress_ratio
        );
        // The particles stay in the x–z plane (the thesis constrained y).
        assert!(p.eps_z > 0.0 && p.eps_x > 0.0);
    }
    // A stiffer shear spring resists the spreading: Psr falls as k̄s/k̄n grows.
    for w in pts.windows(2) {
        assert!(w[1].psr < w[0].psr);
    }
}

#[test]
fn closed_form_limits() {
    // k̄s = 0: the top bonds push only along their axes: a = √3 w / 9, Psr = 1/3.
    assert!((psr_closed_form(0.0) - 1.0 / 3.0).abs() < 1e-15);
    // Monotone decreasing in k̄s/k̄n.
    assert!(psr_closed_form(0.5) > psr_closed_form(0.9));
}
