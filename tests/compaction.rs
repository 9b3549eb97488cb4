//! The isotropic compaction of the packing before bonding (`CylinderTest::compaction`):
//! the bonds per particle become even along the axis, the ends included.

use dembond::lab::cylinder::{self, Compaction, CylinderTest};

/// Bonds per particle in each tenth of the specimen's height (by the centres).
fn coordination_by_tenth(t: &CylinderTest) -> ([f64; 10], f64) {
    let s = cylinder::make_specimen(t).unwrap();
    let (w, l0) = cylinder::build_world(t, &s).unwrap();
    let x = &w.state().position;
    let z0 = cylinder::bottom_face_z(&w);
    let tenth = |k: usize| (((x[k].z - z0) / l0 * 10.0) as usize).min(9);
    let mut particles = [0usize; 10];
    let mut ends = [0usize; 10];
    for k in 0..w.len() {
        particles[tenth(k)] += 1;
    }
    for &[a, b] in &w.bonds().pairs {
        ends[tenth(a as usize)] += 1;
        ends[tenth(b as usize)] += 1;
    }
    (
        std::array::from_fn(|k| ends[k] as f64 / particles[k] as f64),
        s.density,
    )
}

/// The two end tenths against the mean of the eight between them.
fn end_over_interior(c: &[f64; 10]) -> f64 {
    let interior = c[1..9].iter().sum::<f64>() / 8.0;
    0.5 * (c[0] + c[9]) / interior
}

/// On the quick specimen (40 × 12.5 mm, 1.25 mm spheres, about 1,200 of them) the
/// rearranged packing's end tenths have far fewer bonds per particle than its
/// interior: the spheres against a plate lose the half-space above it, and the
/// rearrangement leaves them only the pairs its last moves pressed together. Pressed
/// isotropically at 0.1 MPa, every sphere carries the stress through its contacts,
/// and the end tenths come within 10 % of the interior. On the default specimen
/// (docs/lab.md) the ends went from 2.81 and 2.84 to 4.72 and 4.69 against an interior
/// of 4.92–5.03. The solid fraction stays within 1 % of the packing's.
#[test]
fn compaction_evens_the_bonds_along_the_axis() {
    let mut t = CylinderTest::preset("quick").unwrap();
    let (before, d0) = coordination_by_tenth(&t);
    t.compaction = Some(Compaction { pressure_pa: 0.1e6 });
    let (after, d1) = coordination_by_tenth(&t);
    eprintln!("before {before:.2?} (density {d0:.4}), after {after:.2?} (density {d1:.4})");
    assert!(end_over_interior(&before) < 0.85, "{before:?}");
    assert!(end_over_interior(&after) > 0.9, "{after:?}");
    assert!((d1 / d0 - 1.0).abs() < 0.01, "{d0} → {d1}");
}

/// A compaction pressure that is not positive is refused by name.
#[test]
fn a_compaction_pressure_must_be_positive() {
    let mut t = CylinderTest::preset("quick").unwrap();
    t.compaction = Some(Compaction { pressure_pa: -1.0 });
    let e = t.validate().unwrap_err().to_string();
    assert!(
        e.contains("compaction.pressure_pa") && e.contains("-1"),
        "{e}"
    );
}

/// `CylinderTest::equalize_coordination` on the compacted quick specimen: the tenths
/// short of the best-bonded one get bonds between their closest unbonded neighbours
/// until each is within 0.02 of it, so every tenth, the ends included, lies within
/// ±0.05 of the mean (the uniformity); the best tenth is left as it was, and
/// no tenth passes it.
#[test]
fn equalized_coordination_is_uniform_along_the_axis() {
    let mut t = CylinderTest::preset("quick").unwrap();
    t.compaction = Some(Compaction { pressure_pa: 0.1e6 });
    let (before, _) = coordination_by_tenth(&t);
    t.equalize_coordination = true;
    let (after, _) = coordination_by_tenth(&t);
    eprintln!("before {before:.3?}, after {after:.3?}");
    let best = before.iter().copied().fold(0.0, f64::max);
    let mean = after.iter().sum::<f64>() / 10.0;
    for (k, (&b, &a)) in before.iter().zip(&after).enumerate() {
        assert!(
            a >= best - cylinder::EQUALIZE_BELOW_BEST,
            "tenth {k}: {a} (best {best})"
        );
        assert!(a <= best + 1e-12, "tenth {k}: {a} passes the best {best}");
        assert!(
            (a - mean).abs() <= 0.05,
            "tenth {k}: {a} against the mean {mean}"
        );
        if b == best {
            assert_eq!(a, b, "the best tenth {k} changed");
        }
    }
    // The ends were the short ones.
    assert!(
        before[0] < best - 0.1 && before[9] < best - 0.1,
        "{before:?}"
    );
}
