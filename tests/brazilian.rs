//! The Brazilian (splitting) test: the disc's geometry and loading, its stress
//! σt = 2P/(πDt), the curved jaws, and the options' validation.

use dembond::lab::cylinder::{self, CylinderTest, Jaws, Loading};

/// A small disc (D 25 mm, t 12.5 mm) of 1.25 mm spheres, with the given jaws.
fn small_disc(jaws: Jaws) -> CylinderTest {
    let mut t = CylinderTest::preset("quick")
        .unwrap()
        .brazilian(25e-3, 12.5e-3);
    t.jaws = jaws;
    t
}

/// The disc lies on its side: its axis along y (extent t), its face in x–z (extent D
/// both ways), and the plates touch its top and bottom particles (flat platens at the
/// extreme sphere surfaces; a jaw's apex there too).
#[test]
fn disc_lies_on_its_side_between_the_plates() {
    for jaws in [Jaws::Flat, Jaws::Curved] {
        let t = small_disc(jaws);
        t.validate().unwrap();
        let s = cylinder::make_specimen(&t).unwrap();
        let ext = |a: usize| {
            let lo = s.centers.iter().zip(&s.radii).map(|(c, r)| c[a] - r);
            let hi = s.centers.iter().zip(&s.radii).map(|(c, r)| c[a] + r);
            (
                lo.fold(f64::INFINITY, f64::min),
                hi.fold(f64::NEG_INFINITY, f64::max),
            )
        };
        let (x, y, z) = (ext(0), ext(1), ext(2));
        // The packer presses spheres against its walls: extents within a tenth of a
        // radius of the container's.
        let tol = 0.1 * t.particle_radius_m;
        assert!((x.1 - x.0 - 25e-3).abs() < tol, "x {x:?}");
        assert!((z.1 - z.0 - 25e-3).abs() < tol, "z {z:?}");
        assert!((y.1 - y.0 - 12.5e-3).abs() < tol, "y {y:?}");
        let (w, l0) = cylinder::build_world(&t, &s).unwrap();
        assert!((l0 - (z.1 - z.0)).abs() < 1e-15);
        // Each plate's nearest particle touches it (gap below 1e-9 m) and none
        // overlaps it.
        for k in 0..2 {
            let view = w.plates()[k].view();
            let gap = (0..w.len())
                .map(|i| {
                    dembond::engine::contact::sphere_plate(&w.state().position[i], &view).1
                        - w.model().radius[i]
                })
                .fold(f64::INFINITY, f64::min);
            assert!(gap.abs() < 1e-9, "{jaws:?} plate {k}: gap {gap}");
        }
        assert_eq!(w.plates()[1].jaw.is_some(), jaws == Jaws::Curved);
        // A flat plate's face is the lowest sphere's bottom; a jaw's apex is there or
        // below (moved back so no sphere beside the lowest overlaps the arc).
        let below = z.0 - cylinder::bottom_face_z(&w);
        match jaws {
            Jaws::Flat => assert!(below.abs() < 1e-15, "{below}"),
            Jaws::Curved => assert!((0.0..0.1 * t.particle_radius_m).contains(&below), "{below}"),
        }
    }
}

/// The stress of a record is 2P/(πDt) with P the top plate's force at that instant,
/// the strain the plates' approach over the diameter: checked at every record of a
/// short run.
#[test]
fn record_stress_is_the_splitting_stress() {
    struct Check {
        area: f64,
        records: usize,
    }
    impl cylinder::Observer for Check {
        fn record(
            &mut self,
            w: Option<&dembond::engine::world::World>,
            r: &cylinder::Record,
            _peak: f64,
        ) -> dembond::Result<()> {
            let w = w.expect("one process holds its world");
            let top = &w.plates()[1];
            assert_eq!(r.stress_pa, top.reaction.z / self.area);
            let l0 = w.plates()[1].center.z
                - w.plates()[0].center.z
                - top.displacement.z
                - 2.0 * top.half_extents.z;
            assert!((r.axial_strain + top.displacement.z / l0).abs() < 1e-12);
            assert!(r.volumetric_strain.is_nan() && r.radial_strain_surface.is_nan());
            self.records += 1;
            Ok(())
        }
    }
    let mut t = small_disc(Jaws::Flat);
    t.max_strain = 2e-4;
    let (d, th) = (25e-3, 12.5e-3);
    assert!((t.stress_area_m2() - std::f64::consts::PI * d * th / 2.0).abs() < 1e-18);
    let s = cylinder::make_specimen(&t).unwrap();
    let mut check = Check {
        area: t.stress_area_m2(),
        records: 0,
    };
    let out = cylinder::run(&t, &s, &mut check).unwrap();
    assert!(check.records > 5 && out.summary.peak_stress_pa > 0.0);
    assert!(out.summary.young_modulus_pa.is_nan());
    assert_eq!(
        out.summary.peak_load_n,
        out.summary.peak_stress_pa * t.stress_area_m2()
    );
}

/// Curved jaws belong to the Brazilian test; the remedies' factors are checked with
/// their names.
#[test]
fn bad_options_name_their_field() {
    let mut t = CylinderTest::preset("quick").unwrap();
    t.jaws = Jaws::Curved;
    let e = t.validate().unwrap_err().to_string();
    assert!(e.contains("jaws"), "{e}");
    assert_eq!(t.loading, Loading::Uniaxial);
    let mut t = small_disc(Jaws::Flat);
    t.bond.moment_factor = 1.5;
    t.bond.friction_angle_deg = 90.0;
    let e = t.validate().unwrap_err().to_string();
    assert!(e.contains("bond.moment_factor") && e.contains("1.5"), "{e}");
    assert!(
        e.contains("bond.friction_angle_deg") && e.contains("90"),
        "{e}"
    );
}

/// A small disc (D 25 mm, t 10 mm, 1,467 spheres of 0.75 mm) between ISRM's curved
/// jaws splits through its centre once its bonds are strong in compression–shear
/// (φ̄ = 70°, β̄ = 0): the broken bonds lie along the loaded diameter (over 80 % within
/// D/6 of it, where damage spread evenly would put 42 %) and reach its middle (over
/// 30 % in the middle half of the diameter, where damage confined to the loading points
/// would put none); fewer than half are within two particle diameters of a jaw. (With
/// the thesis's bond, β̄ = 1 and φ̄ = 0, the same disc crushes at the jaws instead:
/// docs/lab.md.)
#[test]
fn small_disc_splits_through_its_centre() {
    let mut t = CylinderTest::preset("quick")
        .unwrap()
        .brazilian(25e-3, 10e-3);
    t.particle_radius_m = 0.75e-3;
    t.loading_rate_m_s = 0.05;
    t.jaws = Jaws::Curved;
    t.plate_springs = cylinder::PlateSprings::BondEquivalent;
    t.bond.friction_angle_deg = 70.0;
    t.bond.moment_factor = 0.0;
    let s = cylinder::make_specimen(&t).unwrap();
    let out = cylinder::run(&t, &s, &mut ()).unwrap();
    let sm = &out.summary;
    let broken = &out.world.bonds().broken;
    let r = t.specimen_radius_m;
    let z_c = cylinder::bottom_face_z(&out.world) + 0.5 * sm.initial_height_m;
    let middle = broken
        .iter()
        .filter(|f| (f.position[2] - z_c).abs() < 0.5 * r)
        .count();
    let middle = middle as f64 / broken.len() as f64;
    println!(
        "σt {:.2} MPa, {} broken, {:.2} in the central band, {:.2} in its middle half, {:.2} near the jaws: {}",
        sm.peak_stress_pa / 1e6,
        broken.len(),
        sm.broken_bonds_central_band_fraction,
        middle,
        sm.broken_bonds_near_plates_fraction,
        sm.stop_reason
    );
    assert!(sm.stop_reason.contains("below"), "{}", sm.stop_reason);
    assert!(broken.len() > 50, "{}", broken.len());
    assert!(sm.broken_bonds_central_band_fraction > 0.8);
    assert!(middle > 0.3, "{middle}");
    assert!(sm.broken_bonds_near_plates_fraction < 0.5);
    // Quasi-static at 0.05 mm/ms: the plates' peaks within 2 %.
    assert!((1.0 - sm.bottom_plate_peak_stress_pa / sm.peak_stress_pa).abs() < 0.02);
}
