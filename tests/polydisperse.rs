//! Poly-disperse specimens from a grading curve in the laboratory tests: the packing
//! follows the curve and each test runs on it; a bad curve names its field.

use dembond::lab::cylinder::{self, CylinderTest, Loading};
use dembond::pack::{Basis, GradingPoint, SizeDistribution};

/// A sieve curve by volume: diameters 2–3 mm, linear in diameter between.
fn grading() -> SizeDistribution {
    SizeDistribution::Grading {
        points: vec![
            GradingPoint {
                diameter_m: 2e-3,
                passing: 0.0,
            },
            GradingPoint {
                diameter_m: 3e-3,
                passing: 1.0,
            },
        ],
        basis: Basis::Volume,
    }
}

/// Every radius is on the curve (1–1.5 mm), the sizes spread over it (by volume, the
/// median diameter 2.5 mm within 0.1 mm), and the uniaxial, Brazilian and triaxial
/// tests each reach a peak on such a specimen.
#[test]
fn grading_curve_specimens_in_all_three_tests() {
    for loading in [Loading::Uniaxial, Loading::Brazilian, Loading::Triaxial] {
        let mut t = CylinderTest::preset("quick").unwrap();
        if loading == Loading::Brazilian {
            t = t.brazilian(25e-3, 12.5e-3);
        }
        t.loading = loading;
        if loading == Loading::Triaxial {
            t.confining_pa = 5e6;
        }
        t.sizes = Some(grading());
        t.validate().unwrap();
        let s = cylinder::make_specimen(&t).unwrap();
        assert!(s.radii.iter().all(|&r| (1e-3..=1.5e-3).contains(&r)));
        // The volume-weighted median diameter of a curve linear from 2 to 3 mm.
        let mut by_size: Vec<f64> = s.radii.clone();
        by_size.sort_by(f64::total_cmp);
        let total: f64 = by_size.iter().map(|r| r.powi(3)).sum();
        let mut acc = 0.0;
        let median = by_size
            .iter()
            .find(|r| {
                acc += r.powi(3);
                acc >= 0.5 * total
            })
            .unwrap();
        assert!((2.0 * median - 2.5e-3).abs() < 0.1e-3, "{median}");
        let out = cylinder::run(&t, &s, &mut ()).unwrap();
        let sm = &out.summary;
        println!(
            "{loading:?}: {} particles, peak {:.2} MPa, {}",
            sm.particles,
            sm.peak_stress_pa / 1e6,
            sm.stop_reason
        );
        assert!(sm.peak_stress_pa > 1e6 && sm.broken_bonds_tension + sm.broken_bonds_shear > 0);
    }
}

/// A grading curve whose diameters do not increase is refused, naming the field.
#[test]
fn bad_grading_names_its_field() {
    let mut t = CylinderTest::preset("quick").unwrap();
    t.sizes = Some(SizeDistribution::Grading {
        points: vec![
            GradingPoint {
                diameter_m: 3e-3,
                passing: 0.0,
            },
            GradingPoint {
                diameter_m: 2e-3,
                passing: 1.0,
            },
        ],
        basis: Basis::Volume,
    });
    let e = t.validate().unwrap_err().to_string();
    assert!(e.contains("sizes."), "{e}");
}
