//! Packing generator tests: small domains, fast in release.

use dembond::pack::*;

fn cyl(r_mm: f64, h_mm: f64) -> Domain {
    Domain::Cylinder {
        radius_m: r_mm * 1e-3,
        height_m: h_mm * 1e-3,
    }
}

#[test]
fn rearrange_box_40_radii_reaches_60_percent() {
    let mut spec = PackSpec::new(
        Domain::Box {
            size_m: [40e-3, 40e-3, 40e-3],
        },
        SizeDistribution::Mono { radius_m: 1e-3 },
        Method::Rearrange,
    );
    spec.target_density = Some(0.60);
    let t = std::time::Instant::now();
    let (p, r) = pack_with_report(&spec).unwrap();
    eprintln!("{:?} {:?}", t.elapsed(), r);
    assert!((r.packing_density - 0.60).abs() < 0.005);
    assert!(r.max_overlap_over_radius < spec.overlap_tolerance);
    let _ = p;
    let _ = cyl(1.0, 1.0);
}
