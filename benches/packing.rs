//! Packing benchmark: the thesis's Table 2 (cylinder 10 mm high, 5 mm radius) and
//! Table 16 (cylinder 80 mm high, 25 mm radius), mono-disperse, for each method.
//!
//! Run: `cargo bench --bench packing`. Environment:
//! - `PACK_BENCH_TABLES` = `2`, `16` or `2,16` (default both);
//! - `PACK_BENCH_METHODS` = `constructive`, `rearrange` or both (default both);
//! - `PACK_BENCH_RADII_MM` = a comma list to run only those radii;
//! - `PACK_BENCH_HUGE=1` adds the Table 2 row of radius 0.05 mm (~0.8 M particles);
//! - `PACK_BENCH_CSV` = a path: also write the rows as CSV (docs/data/packing_density.csv);
//! - `PACK_BENCH_TARGET` = a solid fraction (e.g. 0.528): pack every row to that target.
//!
//! Prints a markdown table: ours beside the thesis.

use std::io::Write;
use std::time::Instant;

use dembond::pack::{Domain, Method, PackSpec, SizeDistribution, pack, report};

struct Row {
    table: u32,
    radius_mm: f64,
    thesis_count: usize,
    thesis_density_pct: f64,
}

fn rows() -> Vec<Row> {
    let t2 = [
        (2.5, 3, 25.0),
        (2.0, 6, 25.6),
        (1.5, 17, 30.06),
        (1.0, 72, 38.4),
        (0.5, 685, 45.63),
        (0.25, 6063, 50.5),
        (0.1, 100_216, 53.4),
        (0.05, 815_821, 54.38),
    ];
    let t16 = [
        (0.5, 161_200, 53.7),
        (0.75, 47_004, 52.8),
        (1.0, 19_529, 52.0),
        (1.25, 9_871, 51.4),
    ];
    let mut v: Vec<Row> = t2
        .iter()
        .map(|&(r, n, d)| Row {
            table: 2,
            radius_mm: r,
            thesis_count: n,
            thesis_density_pct: d,
        })
        .collect();
    v.extend(t16.iter().map(|&(r, n, d)| Row {
        table: 16,
        radius_mm: r,
        thesis_count: n,
        thesis_density_pct: d,
    }));
    v
}

fn main() {
    let env = |k: &str| std::env::var(k).ok().filter(|s| !s.is_empty());
    let tables: Vec<u32> = env("PACK_BENCH_TABLES")
        .map(|s| {
            s.split(',')
                .map(|t| t.trim().parse().expect("PACK_BENCH_TABLES"))
                .collect()
        })
        .unwrap_or(vec![2, 16]);
    let methods: Vec<Method> = env("PACK_BENCH_METHODS")
        .map(|s| {
            s.split(',')
                .map(|m| match m.trim() {
                    "constructive" => Method::Constructive,
                    "rearrange" => Method::Rearrange,
                    o => panic!("PACK_BENCH_METHODS: unknown method {o}"),
                })
                .collect()
        })
        .unwrap_or(vec![Method::Constructive, Method::Rearrange]);
    let radii: Option<Vec<f64>> = env("PACK_BENCH_RADII_MM").map(|s| {
        s.split(',')
            .map(|t| t.trim().parse().expect("PACK_BENCH_RADII_MM"))
            .collect()
    });
    let target: Option<f64> =
        env("PACK_BENCH_TARGET").map(|s| s.parse().expect("PACK_BENCH_TARGET"));
    let huge = env("PACK_BENCH_HUGE").is_some_and(|s| s != "0");
    let mut csv = env("PACK_BENCH_CSV").map(|p| {
        let mut f = std::fs::File::create(&p).expect("PACK_BENCH_CSV");
        writeln!(
            f,
            "table,domain_radius_mm,domain_height_mm,particle_radius_mm,method,particle_count,\
             packing_density,mean_coordination,max_overlap_over_radius,wall_time_s,thesis_count,thesis_density"
        )
        .unwrap();
        f
    });
    println!(
        "| table | radius (mm) | method | particles | thesis | density (%) | thesis (%) | coordination | max overlap / R | time (s) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for row in rows() {
        if !tables.contains(&row.table) {
            continue;
        }
        if let Some(rs) = &radii {
            if !rs.iter().any(|&r| (r - row.radius_mm).abs() < 1e-9) {
                continue;
            }
        } else if row.table == 2 && row.radius_mm < 0.075 && !huge {
            continue;
        }
        let (dr, dh) = if row.table == 2 {
            (5.0, 10.0)
        } else {
            (25.0, 80.0)
        };
        let domain = Domain::Cylinder {
            radius_m: dr * 1e-3,
            height_m: dh * 1e-3,
        };
        for &m in &methods {
            let mut spec = PackSpec::new(
                domain.clone(),
                SizeDistribution::Mono {
                    radius_m: row.radius_mm * 1e-3,
                },
                m,
            );
            spec.target_density = target;
            let t0 = Instant::now();
            let p = match pack(&spec) {
                Ok(p) => p,
                Err(e) => {
                    println!("| {} | {} | {m} | failed: {e} |", row.table, row.radius_mm);
                    continue;
                }
            };
            let dt = t0.elapsed().as_secs_f64();
            let r = report(&p, &domain, spec.bond_gap_m);
            println!(
                "| {} | {} | {m} | {} | {} | {:.2} | {} | {:.2} | {:.1e} | {:.2} |",
                row.table,
                row.radius_mm,
                r.particle_count,
                row.thesis_count,
                100.0 * r.packing_density,
                row.thesis_density_pct,
                r.mean_coordination,
                r.max_overlap_over_radius,
                dt
            );
            if let Some(f) = csv.as_mut() {
                writeln!(
                    f,
                    "{},{dr},{dh},{},{m},{},{:.6},{:.4},{:.3e},{:.3},{},{}",
                    row.table,
                    row.radius_mm,
                    r.particle_count,
                    r.packing_density,
                    r.mean_coordination,
                    r.max_overlap_over_radius,
                    dt,
                    row.thesis_count,
                    row.thesis_density_pct / 100.0
                )
                .unwrap();
            }
        }
    }
}
