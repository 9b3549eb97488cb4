//! The triaxial test: the flexible membrane holds its pressure as the specimen bulges,
//! the peak rises with confinement, and at zero pressure the test is uniaxial
//! compression bit for bit.

use dembond::engine::world::World;
use dembond::lab::cylinder::{self, CylinderTest, Loading, Record};
use dembond::lab::measure::LateralGauge;

fn quick_triaxial(p_pa: f64) -> CylinderTest {
    let mut t = CylinderTest::preset("quick").unwrap();
    t.loading = Loading::Triaxial;
    t.confining_pa = p_pa;
    t
}

/// The membrane's total radial force over the mantle's area, drawn independently from
/// the thesis's gauge (2π (D/2 + r) H, D the mean of its six diameters between
/// outermost particles' centres, H the plates' gap), is within 2 % of p at every record,
/// before the peak and after it, while the failing specimen bulges to over 1 % radial
/// strain. (Measured: 0.75 % and 1.2 %.)
#[test]
fn membrane_holds_its_pressure_as_the_specimen_bulges() {
    struct Check {
        p: f64,
        r: f64,
        gauge: LateralGauge,
        worst: f64,
        worst_after_peak: f64,
        max_radial: f64,
        radial_at_peak: f64,
        records: usize,
    }
    impl cylinder::Observer for Check {
        fn record(&mut self, w: Option<&World>, rec: &Record, peak: f64) -> dembond::Result<()> {
            let w = w.expect("one process holds its world");
            let f = w.external_forces().expect("membrane forces");
            let radial: f64 = f.iter().map(|v| v.norm()).sum();
            let h = cylinder::top_face_z(w) - cylinder::bottom_face_z(w);
            let d = self.gauge.diameter(&w.state().position);
            let area = 2.0 * std::f64::consts::PI * (0.5 * d + self.r) * h;
            let error = (radial / area / self.p - 1.0).abs();
            if rec.stress_pa >= peak {
                self.worst = self.worst.max(error);
                self.radial_at_peak = rec.radial_strain;
            } else {
                self.worst_after_peak = self.worst_after_peak.max(error);
            }
            self.max_radial = self.max_radial.max(rec.radial_strain);
            self.records += 1;
            Ok(())
        }
    }
    // Past the peak, down to a fifth of it, so the failing specimen bulges.
    let mut t = quick_triaxial(5e6);
    t.stop_below_peak = 0.2;
    t.max_strain = 0.05;
    let s = cylinder::make_specimen(&t).unwrap();
    let (w, progress) = cylinder::start(&t, &s).unwrap();
    assert!(progress.consolidation_steps > 0);
    let mut check = Check {
        p: t.confining_pa,
        r: t.particle_radius_m,
        gauge: progress.gauge.clone(),
        worst: 0.0,
        worst_after_peak: 0.0,
        max_radial: 0.0,
        radial_at_peak: 0.0,
        records: 0,
    };
    let out = cylinder::continue_run(w, progress, &mut check).unwrap();
    println!(
        "worst pressure error {:.3} % to the peak (radial strain there {:.5}), {:.3} % after it (radial strain up to {:.4}), {} records, q peak {:.2} MPa",
        100.0 * check.worst,
        check.radial_at_peak,
        100.0 * check.worst_after_peak,
        check.max_radial,
        check.records,
        out.summary.peak_stress_pa / 1e6
    );
    assert!(check.records > 50);
    assert!(check.max_radial > 1e-2, "{}", check.max_radial);
    assert!(check.worst < 0.02, "{}", check.worst);
    assert!(check.worst_after_peak < 0.02, "{}", check.worst_after_peak);
}

/// σ1 at the peak rises with the confining pressure, 0 and 20 MPa on the quick
/// specimen, for bonds with a friction angle (φ̄ = 30°) and for the thesis's. (The
/// thesis's bond has a shear strength that does not grow with compression, so its rise
/// is small: docs/lab.md.)
#[test]
fn peak_rises_with_confinement() {
    for phi in [30.0, 0.0] {
        let mut sigma1 = Vec::new();
        for p in [0.0, 20e6] {
            let mut t = quick_triaxial(p);
            t.bond.friction_angle_deg = phi;
            let s = cylinder::make_specimen(&t).unwrap();
            let out = cylinder::run(&t, &s, &mut ()).unwrap();
            let sm = &out.summary;
            assert!(sm.stop_reason.contains("below"), "{}", sm.stop_reason);
            sigma1.push(sm.peak_stress_pa + p);
        }
        println!("φ̄ {phi}°: σ1 at the peak {sigma1:?}");
        assert!(sigma1[1] > sigma1[0], "{sigma1:?}");
    }
}

/// A triaxial test at zero pressure is the uniaxial test: the same records, bit for
/// bit (the membrane's forces are exact zeros and the deviator subtracts 0).
#[test]
fn zero_pressure_is_uniaxial_compression() {
    let u = CylinderTest::preset("quick").unwrap();
    let t = quick_triaxial(0.0);
    let s = cylinder::make_specimen(&u).unwrap();
    let a = cylinder::run(&u, &s, &mut ()).unwrap();
    let b = cylinder::run(&t, &s, &mut ()).unwrap();
    assert_eq!(a.records.len(), b.records.len());
    for (x, y) in a.records.iter().zip(&b.records) {
        assert_eq!(x.stress_pa.to_bits(), y.stress_pa.to_bits());
        assert_eq!(x.radial_strain.to_bits(), y.radial_strain.to_bits());
    }
}

/// Bad pressures name their field: negative, or a pressure on another test.
#[test]
fn bad_pressures_name_their_field() {
    let e = quick_triaxial(-1.0).validate().unwrap_err().to_string();
    assert!(e.contains("confining_pa") && e.contains("-1"), "{e}");
    let mut t = CylinderTest::preset("quick").unwrap();
    t.confining_pa = 5e6;
    let e = t.validate().unwrap_err().to_string();
    assert!(e.contains("confining_pa") && e.contains("triaxial"), "{e}");
}

/// A triaxial run (membrane and all) and a Brazilian run with curved jaws, saved to a
/// checkpoint in the middle of loading and resumed from it, end with the records of
/// the uninterrupted run, bit for bit.
#[test]
fn resumed_triaxial_and_brazilian_runs_match_uninterrupted_ones() {
    use dembond::lab::cylinder_checkpoint as ckpt;
    struct SaveOnce {
        dir: std::path::PathBuf,
        saved_at: Option<u64>,
    }
    impl cylinder::Observer for SaveOnce {
        fn checkpoint(
            &mut self,
            p: &cylinder::RunProgress,
        ) -> dembond::Result<Option<dembond::lab::runner::CheckpointFile>> {
            if self.saved_at.is_some() {
                return Ok(None);
            }
            self.saved_at = Some(p.step);
            ckpt::file(&self.dir, p, 0).map(Some)
        }
    }
    let mut brazilian = CylinderTest::preset("quick")
        .unwrap()
        .brazilian(25e-3, 12.5e-3);
    brazilian.jaws = cylinder::Jaws::Curved;
    for mut t in [quick_triaxial(5e6), brazilian] {
        t.checkpoint_every_steps = 1500;
        t.checkpoint_every_minutes = 0.0;
        let s = cylinder::make_specimen(&t).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let mut obs = SaveOnce {
            dir: dir.path().to_path_buf(),
            saved_at: None,
        };
        let straight = cylinder::run(&t, &s, &mut obs).unwrap();
        let at = obs.saved_at.expect("a checkpoint mid-run");
        let (w, saved) = ckpt::load(dir.path()).unwrap();
        assert_eq!(saved.progress.step, at);
        assert!(at < straight.summary.steps);
        let resumed = cylinder::continue_run(w, saved.progress, &mut ()).unwrap();
        assert_eq!(
            straight.records.len(),
            resumed.records.len(),
            "{:?}",
            t.loading
        );
        for (a, b) in straight.records.iter().zip(&resumed.records) {
            for (x, y) in dembond::lab::cylinder_output::record_values(a)
                .iter()
                .zip(dembond::lab::cylinder_output::record_values(b).iter())
            {
                assert_eq!(x.to_bits(), y.to_bits(), "{:?}", t.loading);
            }
        }
        assert_eq!(straight.world.bonds().broken, resumed.world.bonds().broken);
    }
}
