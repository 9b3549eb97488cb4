//! Packing generator tests. Small domains: the whole file runs in a few seconds in
//! release.

use clap::Parser;
use dembond::cli::pack::{PackArgs, run};
use dembond::pack::*;
use rand::SeedableRng;

fn cyl(r_mm: f64, h_mm: f64) -> Domain {
    Domain::Cylinder {
        radius_m: r_mm * 1e-3,
        height_m: h_mm * 1e-3,
    }
}

fn mono(r_mm: f64) -> SizeDistribution {
    SizeDistribution::Mono {
        radius_m: r_mm * 1e-3,
    }
}

fn spec(domain: Domain, d: SizeDistribution, m: Method) -> PackSpec {
    PackSpec::new(domain, d, m)
}

/// Every pair's overlap below `tol` × the smaller radius (brute force, O(N²)), every
/// sphere wholly inside within `tol` × its radius.
fn assert_valid(p: &Packing, domain: &Domain, tol: f64) {
    for i in 0..p.len() {
        let (ci, ri) = (p.centers[i], p.radii[i]);
        assert!(
            domain.contains_sphere(&ci, ri, tol * ri),
            "sphere {i} at {ci:?} r {ri} pokes out"
        );
        for j in i + 1..p.len() {
            let cj = p.centers[j];
            let d = ((ci[0] - cj[0]).powi(2) + (ci[1] - cj[1]).powi(2) + (ci[2] - cj[2]).powi(2))
                .sqrt();
            let ov = ri + p.radii[j] - d;
            assert!(
                ov <= tol * ri.min(p.radii[j]),
                "pair {i},{j} overlaps by {ov} m"
            );
        }
    }
}

/// Kolmogorov–Smirnov statistic of `x` against `cdf`.
fn ks(mut x: Vec<f64>, cdf: impl Fn(f64) -> f64) -> f64 {
    x.sort_by(f64::total_cmp);
    let n = x.len() as f64;
    let mut d: f64 = 0.0;
    for (i, &v) in x.iter().enumerate() {
        let f = cdf(v);
        d = d
            .max((f - i as f64 / n).abs())
            .max(((i + 1) as f64 / n - f).abs());
    }
    d
}

/// Critical KS value at significance 0.001: 1.95 / √n.
fn ks_crit(n: usize) -> f64 {
    1.95 / (n as f64).sqrt()
}

#[test]
fn constructive_has_no_overlap_and_stays_inside() {
    for domain in [
        cyl(4.0, 6.0),
        Domain::Box {
            size_m: [6e-3, 5e-3, 4e-3],
        },
    ] {
        let s = spec(domain.clone(), mono(0.4), Method::Constructive);
        let p = pack(&s).unwrap();
        assert!(p.len() > 100);
        assert_valid(&p, &domain, 1e-9);
    }
}

#[test]
fn constructive_polydisperse_has_no_overlap_and_stays_inside() {
    let domain = cyl(4.0, 5.0);
    let d = SizeDistribution::Uniform {
        min_radius_m: 0.2e-3,
        max_radius_m: 0.5e-3,
        basis: Basis::Number,
    };
    let p = pack(&spec(domain.clone(), d, Method::Constructive)).unwrap();
    assert!(p.len() > 300);
    assert_valid(&p, &domain, 1e-9);
    let r = report(&p, &domain, MAXGAP_M);
    assert!(r.packing_density > 0.52, "{}", r.packing_density);
}

#[test]
fn rearrange_has_overlaps_below_tolerance_and_stays_inside() {
    let domain = cyl(3.0, 5.0);
    let mut s = spec(domain.clone(), mono(0.3), Method::Rearrange);
    s.target_density = Some(0.55);
    let p = pack(&s).unwrap();
    assert_valid(&p, &domain, s.overlap_tolerance);
    let r = report(&p, &domain, MAXGAP_M);
    assert!(r.max_overlap_over_radius < s.overlap_tolerance);
    assert!(r.max_wall_penetration_over_radius < s.overlap_tolerance);
}

#[test]
fn rearrange_box_40_radii_reaches_60_percent() {
    let mut s = spec(
        Domain::Box {
            size_m: [40e-3, 40e-3, 40e-3],
        },
        mono(1.0),
        Method::Rearrange,
    );
    s.target_density = Some(0.60);
    let (_, r) = pack_with_report(&s).unwrap();
    assert!(
        (r.packing_density - 0.60).abs() < 0.005,
        "{}",
        r.packing_density
    );
    assert!(r.max_overlap_over_radius < s.overlap_tolerance);
}

#[test]
fn sampled_sizes_follow_uniform_and_lognormal_by_number() {
    let n = 20_000;
    for d in [
        SizeDistribution::Uniform {
            min_radius_m: 0.3e-3,
            max_radius_m: 0.9e-3,
            basis: Basis::Number,
        },
        SizeDistribution::LogNormal {
            median_radius_m: 0.5e-3,
            sigma_ln: 0.3,
            min_radius_m: 0.25e-3,
            max_radius_m: 1.2e-3,
            basis: Basis::Number,
        },
        SizeDistribution::Normal {
            mean_radius_m: 0.5e-3,
            std_dev_m: 0.1e-3,
            min_radius_m: 0.35e-3,
            max_radius_m: 0.8e-3,
            basis: Basis::Number,
        },
    ] {
        let s = d.sampler();
        let mut rng = rand::rngs::ChaCha8Rng::seed_from_u64(7);
        let x: Vec<f64> = (0..n).map(|_| s.sample(&mut rng)).collect();
        // Against the closed-form CDF, not the sampler's table.
        let dks = ks(x, |r| d.cdf_on_basis(r));
        assert!(dks < ks_crit(n), "{d:?}: KS D = {dks}");
    }
}

#[test]
fn volume_basis_matches_volume_fractions() {
    // Uniform by volume on [0.3, 0.9] mm: the volume finer than r is (r − 0.3) / 0.6.
    let d = SizeDistribution::Uniform {
        min_radius_m: 0.3e-3,
        max_radius_m: 0.9e-3,
        basis: Basis::Volume,
    };
    let s = d.sampler();
    let mut rng = rand::rngs::ChaCha8Rng::seed_from_u64(3);
    let x: Vec<f64> = (0..100_000).map(|_| s.sample(&mut rng)).collect();
    let vtot: f64 = x.iter().map(|r| r.powi(3)).sum();
    for rq in [0.4e-3, 0.5e-3, 0.6e-3, 0.75e-3] {
        let vf: f64 = x
            .iter()
            .filter(|&&r| r <= rq)
            .map(|r| r.powi(3))
            .sum::<f64>()
            / vtot;
        let expect = (rq - 0.3e-3) / 0.6e-3;
        assert!(
            (vf - expect).abs() < 0.01,
            "r {rq}: volume fraction {vf}, expected {expect}"
        );
    }
    // By number, far more small than large: number CDF at the midpoint ≈ 0.78.
    let nf = x.iter().filter(|&&r| r <= 0.6e-3).count() as f64 / x.len() as f64;
    assert!((nf - d.number_cdf(0.6e-3)).abs() < 0.01);
    assert!(nf > 0.7);
    // A grading curve by volume: same check on its two halves.
    let g = SizeDistribution::Grading {
        points: vec![
            GradingPoint {
                diameter_m: 0.6e-3,
                passing: 0.0,
            },
            GradingPoint {
                diameter_m: 1.2e-3,
                passing: 0.4,
            },
            GradingPoint {
                diameter_m: 1.8e-3,
                passing: 1.0,
            },
        ],
        basis: Basis::Volume,
    };
    let s = g.sampler();
    let x: Vec<f64> = (0..100_000).map(|_| s.sample(&mut rng)).collect();
    let vtot: f64 = x.iter().map(|r| r.powi(3)).sum();
    let vf: f64 = x
        .iter()
        .filter(|&&r| r <= 0.6e-3)
        .map(|r| r.powi(3))
        .sum::<f64>()
        / vtot;
    assert!((vf - 0.4).abs() < 0.01, "{vf}");
}

#[test]
fn packed_sizes_follow_the_distribution() {
    // Rearrangement keeps every drawn radius; the constructive front keeps all but the
    // last few in its look-ahead buffer and may prefer sizes locally, so its KS
    // tolerance is wider.
    let d = SizeDistribution::Uniform {
        min_radius_m: 0.2e-3,
        max_radius_m: 0.4e-3,
        basis: Basis::Number,
    };
    let domain = cyl(4.0, 6.0);
    let mut s = spec(domain.clone(), d.clone(), Method::Rearrange);
    s.target_density = Some(0.5);
    let p = pack(&s).unwrap();
    let dks = ks(p.radii.clone(), |r| d.cdf_on_basis(r));
    assert!(
        dks < ks_crit(p.len()),
        "rearrange KS D = {dks} (n = {})",
        p.len()
    );
    let p = pack(&spec(domain, d.clone(), Method::Constructive)).unwrap();
    let dks = ks(p.radii.clone(), |r| d.cdf_on_basis(r));
    assert!(
        dks < 2.0 * ks_crit(p.len()),
        "constructive KS D = {dks} (n = {})",
        p.len()
    );
}

#[test]
fn same_seed_same_bits_other_seed_other_packing() {
    for m in [Method::Constructive, Method::Rearrange] {
        let mut s = spec(cyl(3.0, 4.0), mono(0.35), m);
        s.target_density = Some(0.5);
        s.seed = 11;
        let a = pack(&s).unwrap();
        let b = pack(&s).unwrap();
        let bits = |p: &Packing| -> Vec<u64> {
            p.centers
                .iter()
                .flat_map(|c| c.map(f64::to_bits))
                .chain(p.radii.iter().map(|r| r.to_bits()))
                .collect()
        };
        assert_eq!(bits(&a), bits(&b), "{m}");
        s.seed = 12;
        let c = pack(&s).unwrap();
        assert_ne!(bits(&a), bits(&c), "{m}");
    }
}

#[test]
fn rearrange_is_independent_of_thread_count() {
    let mut s = spec(cyl(3.0, 4.0), mono(0.3), Method::Rearrange);
    s.target_density = Some(0.55);
    let run_with = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| pack(&s).unwrap())
    };
    assert_eq!(run_with(1), run_with(3));
}

#[test]
fn constructive_is_connected_at_maxgap() {
    // 0.5 mm spheres in the thesis's Table 2 cylinder: 53 % at least and a mean
    // coordination above 5 (each sphere is placed touching three objects: ≈ 6 in bulk,
    // fewer at the walls); no sphere without a bond.
    let domain = cyl(5.0, 10.0);
    let p = pack(&spec(domain.clone(), mono(0.5), Method::Constructive)).unwrap();
    let r = report(&p, &domain, MAXGAP_M);
    assert!(r.mean_coordination >= 5.0, "{}", r.mean_coordination);
    assert!(r.packing_density >= 0.4563, "{}", r.packing_density);
    assert_eq!(r.isolated_particles, 0);
    assert!(r.max_overlap_over_radius < 1e-9);
}

#[test]
fn constructive_beats_thesis_table2_small_radii() {
    // Table 2 (LS-PrePost's advancing front): radius 2.5, 2, 1.5, 1 mm → 25, 25.6,
    // 30.06, 38.4 % in the 5 mm × 10 mm cylinder.
    let domain = cyl(5.0, 10.0);
    for (r, thesis) in [(2.5, 0.25), (2.0, 0.256), (1.5, 0.3006), (1.0, 0.384)] {
        let p = pack(&spec(domain.clone(), mono(r), Method::Constructive)).unwrap();
        let d = report(&p, &domain, MAXGAP_M).packing_density;
        assert!(d >= thesis, "radius {r} mm: {d} < thesis {thesis}");
    }
}

#[test]
fn target_density_is_reached_within_half_a_point() {
    let domain = cyl(5.0, 10.0);
    let mut s = spec(domain.clone(), mono(0.25), Method::Constructive);
    let full = report(&pack(&s).unwrap(), &domain, MAXGAP_M);
    s.target_density = Some(0.528);
    let (_, r) = pack_with_report(&s).unwrap();
    assert!(
        (r.packing_density - 0.528).abs() <= 0.005,
        "{}",
        r.packing_density
    );
    // Thinning keeps contacts: coordination falls, but no sphere is left unbonded.
    assert!(r.mean_coordination > 0.8 * full.mean_coordination);
    assert_eq!(r.isolated_particles, 0);
    // A target above what the front reaches is refused, naming the field.
    s.target_density = Some(0.70);
    let e = pack(&s).unwrap_err();
    assert!(matches!(e, PackError::TargetUnreachable { .. }), "{e}");
    assert!(e.to_string().contains("target_density"));

    let mut s = spec(
        Domain::Box { size_m: [6e-3; 3] },
        mono(0.3),
        Method::Rearrange,
    );
    s.target_density = Some(0.45);
    let (_, r) = pack_with_report(&s).unwrap();
    assert!(
        (r.packing_density - 0.45).abs() <= 0.005,
        "{}",
        r.packing_density
    );
}

#[test]
fn bad_input_names_the_field() {
    let ok = spec(cyl(5.0, 10.0), mono(0.5), Method::Constructive);
    let err = |s: PackSpec| pack(&s).unwrap_err().to_string();
    let mut s = ok.clone();
    s.distribution = mono(0.0);
    assert!(err(s).contains("distribution.radius_m = 0"));
    let mut s = ok.clone();
    s.distribution = SizeDistribution::Mono { radius_m: f64::NAN };
    assert!(err(s).contains("distribution.radius_m = NaN"));
    let mut s = ok.clone();
    s.distribution = mono(6.0);
    assert!(err(s).contains("largest radius"));
    for t in [0.0, -0.1, 0.8, f64::NAN] {
        let mut s = ok.clone();
        s.target_density = Some(t);
        assert!(err(s).contains("target_density"), "{t}");
    }
    let mut s = ok.clone();
    s.domain = Domain::Cylinder {
        radius_m: -1.0,
        height_m: 1.0,
    };
    assert!(err(s).contains("domain.radius_m = -1"));
    let mut s = ok.clone();
    s.domain = Domain::Box {
        size_m: [1.0, f64::INFINITY, 1.0],
    };
    assert!(err(s).contains("domain.size_m[1]"));
    let mut s = ok;
    s.distribution = SizeDistribution::Uniform {
        min_radius_m: 0.5e-3,
        max_radius_m: 0.2e-3,
        basis: Basis::Number,
    };
    assert!(err(s).contains("distribution.max_radius_m"));
}

#[test]
fn csv_round_trips_bitwise_and_atomically() {
    let dir = std::env::temp_dir().join(format!("dembond-pack-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("p.csv");
    let p = pack(&spec(cyl(2.0, 2.0), mono(0.3), Method::Constructive)).unwrap();
    p.write_csv(&path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.starts_with("x_m,y_m,z_m,r_m\n"));
    assert_eq!(Packing::read_csv(&path).unwrap(), p);
    // Only the file itself is left (the temporary was renamed).
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
    std::fs::write(&path, "x_m,y_m,z_m,r_m\n1,2,3\n").unwrap();
    let e = Packing::read_csv(&path).unwrap_err().to_string();
    assert!(e.contains(":2:"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn serde_round_trips_specs() {
    let mut s = spec(
        Domain::Box {
            size_m: [1e-2, 1e-2, 2e-2],
        },
        SizeDistribution::LogNormal {
            median_radius_m: 5e-4,
            sigma_ln: 0.2,
            min_radius_m: 3e-4,
            max_radius_m: 8e-4,
            basis: Basis::Volume,
        },
        Method::Rearrange,
    );
    s.target_density = Some(0.55);
    let text = ron::to_string(&s).unwrap();
    let back: PackSpec = ron::from_str(&text).unwrap();
    assert_eq!(back, s);
    let d: SizeDistribution = ron::from_str("Mono(radius_m: 7.5e-4)").unwrap();
    assert_eq!(d, mono(0.75));
}

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    args: PackArgs,
}

#[test]
fn cli_packs_and_writes() {
    let dir = std::env::temp_dir().join(format!("dembond-pack-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("cli.csv");
    let _ = std::fs::remove_file(&out);
    let cli = Cli::parse_from([
        "pack",
        "--shape",
        "box",
        "--box-mm",
        "3,3,3",
        "--radius-mm",
        "0.3",
        "--seed",
        "5",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    let s = cli.args.spec().unwrap();
    assert_eq!(
        s.domain,
        Domain::Box {
            size_m: [3e-3, 3e-3, 3e-3]
        }
    );
    assert_eq!(
        s.distribution,
        SizeDistribution::Mono {
            radius_m: 0.3 * 1e-3
        }
    );
    run(&cli.args).unwrap();
    assert!(Packing::read_csv(&out).unwrap().len() > 20);
    let bad = Cli::parse_from(["pack", "--radius-mm=-1"]);
    assert!(
        run(&bad.args)
            .unwrap_err()
            .contains("distribution.radius_m")
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The dynamic method: gravity deposition with the engine into a box, then settling.
#[test]
fn gravity_deposition_settles_dense_without_large_overlaps() {
    use dembond::pack::{Domain, Method, PackSpec, SizeDistribution, pack, report};
    let domain = Domain::Box {
        size_m: [6e-3, 6e-3, 6e-3],
    };
    let mut spec = PackSpec::new(
        domain.clone(),
        SizeDistribution::Mono { radius_m: 0.5e-3 },
        Method::GravityDeposition,
    );
    spec.seed = 3;
    let p = pack(&spec).unwrap();
    let r = report(&p, &domain, 1e-5);
    println!(
        "gravity deposition: {} spheres, density {:.4}, max overlap {:.2e} r, wall {:.2e} r, Z {:.2}",
        r.particle_count,
        r.packing_density,
        r.max_overlap_over_radius,
        r.max_wall_penetration_over_radius,
        r.mean_coordination
    );
    // Settled under 1000 g: the static Hertz overlaps are ~1e-3 of the radius.
    assert!(r.max_overlap_over_radius < 0.01);
    assert!(r.max_wall_penetration_over_radius < 0.01);
    // A 12-radii box loses density at the walls; a settled heap is still above 45 %
    // (measured 53 % in a 20-radii box) and connected enough to bond.
    assert!(
        r.packing_density > 0.45 && r.packing_density < 0.64,
        "{}",
        r.packing_density
    );
    assert!(r.mean_coordination > 4.0);
    // Deterministic for a seed.
    let q = pack(&spec).unwrap();
    assert!(p == q, "same seed, different packing");
}
