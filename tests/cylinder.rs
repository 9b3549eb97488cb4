//! The cylinder compression protocol on a small specimen at a fast rate (the `quick`
//! preset: 40 × 12.5 mm, ~1.2k particles of radius 1.25 mm, 1 mm/ms): it must show a
//! peak, a softening branch and bonds broken in both modes, and write every output.

use dembond::lab::cylinder::{self, CylinderTest, thesis_density};
use dembond::lab::cylinder_output::{FileObserver, HEADER, write_final};

#[test]
fn quick_cylinder_peaks_softens_and_breaks_bonds_in_both_modes() {
    let t = CylinderTest::preset("quick").unwrap();
    let s = cylinder::make_specimen(&t).unwrap();
    // Packed at the thesis's density for the radius (Table 16: 51.4 % at 1.25 mm).
    assert!((s.density - 0.514).abs() < 0.005, "density {}", s.density);
    let dir = tempfile::tempdir().unwrap();
    let mut obs = FileObserver::create(dir.path()).unwrap();
    let out = cylinder::run(&t, &s, &mut obs).unwrap();
    obs.flush().unwrap();
    write_final(dir.path(), &out).unwrap();
    let sm = &out.summary;
    println!(
        "peak {:.2} MPa at {:.5}, E {:.2} GPa, ν {:.3} / {:.3}, broken {} T {} S, {}",
        sm.peak_stress_pa / 1e6,
        sm.strain_at_peak,
        sm.young_modulus_pa / 1e9,
        sm.poisson_ratio,
        sm.poisson_ratio_surface,
        sm.broken_bonds_tension,
        sm.broken_bonds_shear,
        sm.stop_reason
    );
    assert_eq!(sm.threads, rayon::current_num_threads());
    // A peak inside the run, then softening to 70 % of it (the stop rule).
    assert!(sm.stop_reason.contains("below"), "{}", sm.stop_reason);
    let last = out.records.last().unwrap();
    assert!(last.stress_pa < 0.7 * sm.peak_stress_pa);
    assert!(last.axial_strain > sm.strain_at_peak);
    assert!(sm.strain_at_peak > 1e-4 && sm.strain_at_peak < t.max_strain);
    // Concrete-like magnitudes (the thesis accepts 10–70 MPa for its specimen; a
    // small specimen is stronger): a broad sanity band, not a calibration.
    assert!(sm.peak_stress_pa > 5e6 && sm.peak_stress_pa < 300e6);
    assert!(sm.young_modulus_pa > 1e9 && sm.young_modulus_pa < 200e9);
    assert!(sm.poisson_ratio > 0.0 && sm.poisson_ratio < 0.5);
    assert!(sm.broken_bonds_tension > 0 && sm.broken_bonds_shear > 0);
    // The secant modulus is 0.4 peak over the strain where the curve crosses it.
    let s40 = 0.4 * sm.peak_stress_pa;
    let e40 = s40 / sm.young_modulus_pa;
    let k = out.records.iter().position(|r| r.stress_pa >= s40).unwrap();
    assert!(out.records[k].axial_strain >= e40 && out.records[k - 1].axial_strain <= e40);
    // Quasi-static enough: kinetic energy a small fraction of the work done.
    assert!(sm.kinetic_over_work_at_peak < 0.05);
    // The plate-force imbalance is what the records say at the peak.
    let pk = &out.records[out
        .records
        .iter()
        .position(|r| r.stress_pa == sm.peak_stress_pa)
        .unwrap()];
    assert_eq!(
        sm.plate_force_imbalance_at_peak,
        (pk.stress_pa - pk.stress_bottom_pa) / pk.stress_pa
    );
    // The bottom plate measures nearly the same strength, and its stress follows the
    // top plate's along the loading branch within the stress waves (this small,
    // fast test: 1 m/s on 40 mm; measured 7.1 % rms and peaks 4.4 % apart).
    println!(
        "plates: rms imbalance {:.4}, peaks {:.2} / {:.2} MPa",
        sm.plate_force_imbalance_rms,
        sm.peak_stress_pa / 1e6,
        sm.bottom_plate_peak_stress_pa / 1e6
    );
    assert!(sm.plate_force_imbalance_rms > 0.0 && sm.plate_force_imbalance_rms < 0.15);
    assert!((sm.bottom_plate_peak_stress_pa / sm.peak_stress_pa - 1.0).abs() < 0.1);
    // Outputs.
    let (header, rows) =
        dembond::io::csv::read_records(dir.path().join("stress_strain.csv")).unwrap();
    assert_eq!(
        header,
        HEADER.iter().map(|s| s.to_string()).collect::<Vec<_>>()
    );
    assert_eq!(rows.len(), out.records.len());
    assert_eq!(rows.last().unwrap()[2], last.stress_pa);
    for f in [
        "summary.json",
        "stress_strain.png",
        "stress_strain.svg",
        "volumetric_strain.png",
        "broken_bonds.png",
        "section_axial_displacement.png",
        "section_lateral_displacement.png",
        "broken_bonds_section.png",
        "broken_bonds_projection.png",
    ] {
        let m = std::fs::metadata(dir.path().join(f)).unwrap();
        assert!(m.len() > 1000, "{f} is too small");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(json["particles"].as_u64().unwrap() as usize, sm.particles);
    assert!(json["peak_stress_pa"].as_f64().unwrap() > 0.0);
    // The crack distribution counts every broken bond once.
    let total: usize = sm.broken_bonds_by_height.iter().sum();
    assert_eq!(total, sm.broken_bonds_tension + sm.broken_bonds_shear);
    assert!((0.0..=1.0).contains(&sm.broken_bonds_near_plates_fraction));
    assert_eq!(json["broken_bonds_by_height"].as_array().unwrap().len(), 10);
    // Coordination by slice: every slice holds bonded particles.
    let c = &sm.bond_coordination_by_height;
    assert!(c.iter().all(|&x| x > 1.0 && x < 12.0), "{c:?}");
}

/// Failure points placed by hand: slices of a tenth of the height, the end bands of
/// two diameters, points beyond the faces in the end slices.
#[test]
fn crack_distribution_bins_failure_points_by_height() {
    use dembond::engine::bond::{BondFailure, FailureMode};
    let at = |z: f64| BondFailure {
        step: 0,
        time_s: 0.0,
        position: [0.0, 0.0, z],
        mode: FailureMode::Shear,
        sigma_max_pa: 0.0,
        tau_max_pa: 0.0,
        particles: [0, 1],
    };
    // Bottom face at z = 1 mm, height 80 mm, radius 1 mm: end bands 4 mm thick.
    let (z0, l0, r) = (1e-3, 80e-3, 1e-3);
    let broken: Vec<BondFailure> = [0.5e-3, 2e-3, 4.9e-3, 5.1e-3, 40e-3, 77.5e-3, 80.9e-3, 82e-3]
        .iter()
        .map(|&z| at(z))
        .collect();
    let (hist, near) = cylinder::crack_distribution(&broken, z0, l0, r);
    assert_eq!(hist, [4, 0, 0, 0, 1, 0, 0, 0, 0, 3]);
    // Within 4 mm of a face: 0.5 (below it), 2, 4.9, 77.5, 80.9, 82 mm; not 5.1 or 40.
    assert!((near - 6.0 / 8.0).abs() < 1e-12, "{near}");
    let (hist, near) = cylinder::crack_distribution(&[], z0, l0, r);
    assert_eq!(hist, [0; 10]);
    assert!(near.is_nan());
}

#[test]
fn thesis_density_interpolates_table_16() {
    assert_eq!(thesis_density(0.75e-3), 0.528);
    assert!((thesis_density(0.875e-3) - 0.524).abs() < 1e-12);
    assert_eq!(thesis_density(0.1e-3), 0.537);
    assert_eq!(thesis_density(2e-3), 0.514);
}

#[test]
fn bad_test_parameters_are_named() {
    let mut t = CylinderTest::preset("paper").unwrap();
    t.particle_radius_m = -1e-3;
    t.loading_rate_m_s = f64::NAN;
    t.particle.poisson_ratio = 0.5;
    t.plate_contact.friction = -0.3;
    t.plate_contact.damping_ratio = 1.5;
    t.bond.max_gap_m = -1e-3;
    let e = t.validate().unwrap_err().to_string();
    assert!(e.contains("bond.max_gap_m = -0.001"), "{e}");
    assert!(e.contains("plate_contact.friction = -0.3"), "{e}");
    assert!(e.contains("plate_contact.damping_ratio = 1.5"), "{e}");
    assert!(e.contains("particle_radius_m = -0.001"), "{e}");
    assert!(e.contains("loading_rate_m_s = NaN"), "{e}");
    assert!(e.contains("particle.poisson_ratio = 0.5"), "{e}");
    let e = CylinderTest::preset("papr").unwrap_err().to_string();
    assert!(e.contains("preset = papr"), "{e}");
    let mut t = CylinderTest::preset("default").unwrap();
    t.end_caps = Some(cylinder::EndCaps {
        thickness_m: 45e-3,
        strength_factor: -2.0,
    });
    let e = t.validate().unwrap_err().to_string();
    assert!(e.contains("end_caps.thickness_m = 0.045"), "{e}");
    assert!(e.contains("end_caps.strength_factor = -2"), "{e}");
}

/// Capped ends: exactly the bonds whose midpoints lie within the cap thickness of a
/// plate face get the factor on both strengths; the others keep the thesis's.
#[test]
fn end_caps_strengthen_only_the_bonds_near_the_plates() {
    let mut t = CylinderTest::preset("quick").unwrap();
    let caps = cylinder::EndCaps {
        thickness_m: 4e-3,
        strength_factor: 2.5,
    };
    t.end_caps = Some(caps);
    t.validate().unwrap();
    let s = cylinder::make_specimen(&t).unwrap();
    let (capped, l0) = cylinder::build_world(&t, &s).unwrap();
    t.end_caps = None;
    let (plain, _) = cylinder::build_world(&t, &s).unwrap();
    assert_eq!(capped.bonds().pairs, plain.bonds().pairs);
    let z0 = cylinder::bottom_face_z(&plain);
    let x = &plain.state().position;
    let (sigma, tau) = (t.bond.tensile_strength_pa, t.bond.shear_strength_pa);
    let mut in_caps = 0;
    for ((pair, a), b) in plain
        .bonds()
        .pairs
        .iter()
        .zip(capped.bonds().props())
        .zip(plain.bonds().props())
    {
        let z = 0.5 * (x[pair[0] as usize].z + x[pair[1] as usize].z) - z0;
        assert_eq!(b.tensile_strength, sigma);
        assert_eq!(a.rest_length, b.rest_length);
        assert_eq!(a.kn_area, b.kn_area);
        if z < 4e-3 || z > l0 - 4e-3 {
            in_caps += 1;
            assert!((a.tensile_strength / sigma - 2.5).abs() < 1e-12);
            assert!((a.shear_strength / tau - 2.5).abs() < 1e-12);
            assert!((a.failure_scale[0] * 2.5 / b.failure_scale[0] - 1.0).abs() < 1e-12);
            assert!((a.failure_scale[3] * 2.5 / b.failure_scale[3] - 1.0).abs() < 1e-12);
        } else {
            assert_eq!(a, b);
        }
    }
    // Two 4 mm caps on a 40 mm specimen: a fifth of the height, a bit less of the
    // bonds (the end layers are the least bonded).
    let share = in_caps as f64 / plain.bonds().len() as f64;
    println!(
        "{in_caps} of {} bonds in the caps ({share:.3})",
        plain.bonds().len()
    );
    assert!(share > 0.08 && share < 0.2, "{share}");
}

/// The rms plate-force imbalance by hand: only records between 20 % and 90 % of the
/// peak count; ±3 % alternating differences give 3 % rms.
#[test]
fn plate_force_imbalance_rms_counts_the_loading_branch_only() {
    use dembond::lab::cylinder::{Record, plate_force_imbalance_rms};
    let peak = 100e6;
    let pre: Vec<Record> = (1..=10)
        .map(|k| {
            let top = 10e6 * k as f64;
            let d = if k % 2 == 0 { 0.03 } else { -0.03 };
            // Outside 20–90 % of the peak (10, 20, 90 and 100 MPa): a large gap that
            // must not count.
            let d = if (3..=8).contains(&k) { d } else { 0.5 };
            Record {
                stress_pa: top,
                stress_bottom_pa: top * (1.0 - d),
                ..Record::default()
            }
        })
        .collect();
    let rms = plate_force_imbalance_rms(&pre, peak);
    assert!((rms - 0.03).abs() < 1e-12, "{rms}");
    assert!(plate_force_imbalance_rms(&pre[..1], peak).is_nan());
}

/// Statistics over seeds by hand: the 0.75 mm strengths of docs/validation.md
/// (44.91, 45.49, 44.14 MPa) give 44.85 ± 0.68 MPa; one value has no spread.
#[test]
fn seed_statistics_are_mean_and_sample_standard_deviation() {
    use dembond::lab::cylinder::{MeanSd, SeedStatistics, Summary};
    let m = MeanSd::of(vec![44.91, 45.49, 44.14]);
    assert!((m.mean - 44.846_666_666_666_67).abs() < 1e-9, "{}", m.mean);
    // Deviations 0.0633, 0.6433, -0.7067: squares sum to 0.917267; / 2, square root.
    assert!(
        (m.sd - (0.917_266_666_666_67f64 / 2.0).sqrt()).abs() < 1e-9,
        "{}",
        m.sd
    );
    assert!((m.sd - 0.677).abs() < 1e-3);
    assert!(MeanSd::of(vec![1.0]).sd.is_nan());
    let a = Summary {
        peak_stress_pa: 40e6,
        strain_at_peak: 0.003,
        poisson_ratio_surface: 0.1,
        ..Summary::default()
    };
    let b = Summary {
        peak_stress_pa: 50e6,
        strain_at_peak: 0.004,
        poisson_ratio_surface: 0.2,
        ..Summary::default()
    };
    let st = SeedStatistics::of(&[(2, &a), (5, &b)]);
    assert_eq!(st.seeds, vec![2, 5]);
    assert_eq!(st.peak_stress_pa.values, vec![40e6, 50e6]);
    assert!((st.peak_stress_pa.mean - 45e6).abs() < 1e-6);
    assert!((st.peak_stress_pa.sd - 50f64.sqrt() * 1e6).abs() < 1e-3);
    assert!((st.strain_at_peak.mean - 0.0035).abs() < 1e-15);
    assert!((st.poisson_ratio_surface.mean - 0.15).abs() < 1e-15);
}
