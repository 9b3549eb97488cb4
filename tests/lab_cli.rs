//! The lab commands on the command line: bad input gets exit status 1 and a message
//! naming the option or field and its value, and nothing is written; a quick sweep
//! writes its table.

use std::process::{Command, Output};

fn dembond(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dembond"))
        .args(args)
        .output()
        .unwrap()
}

/// Asserts that a command exited 0, showing its stderr where it did not.
fn succeeded(r: &Output) {
    assert_eq!(
        r.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
}

/// Each bad input names what is wrong, exits 1 and leaves no output folder.
#[test]
fn bad_lab_input_names_the_field_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = out.to_str().unwrap();
    for (args, expected) in [
        (
            vec!["triaxial", "--confining-mpa=-5", "--out", o],
            "--confining-mpa",
        ),
        (
            vec!["triaxial", "--confining-mpa", "5,5", "--out", o],
            "5 is given twice",
        ),
        (
            vec![
                "sweep",
                "--parameter",
                "max-gap-mm",
                "--values",
                "0.01,0.01",
                "--out",
                o,
            ],
            "0.01 is given twice",
        ),
        (
            vec![
                "sweep",
                "--parameter",
                "max-gap-mm",
                "--values",
                "0.01,5",
                "--out",
                o,
            ],
            "bond.max_gap_m",
        ),
        (
            vec!["brazilian", "--diameter-mm", "0", "--out", o],
            "specimen_radius_m",
        ),
        (
            vec!["brazilian", "--moment-factor", "2", "--out", o],
            "bond.moment_factor",
        ),
        (
            vec!["cylinder", "--bond-friction-deg", "95", "--out", o],
            "bond.friction_angle_deg",
        ),
        (
            vec!["cylinder", "--distribution", "Mono()", "--out", o],
            "--distribution",
        ),
        // Without mpirun a decomposition would change nothing: refused, not ignored.
        (
            vec!["cylinder", "--decomposition-skin-mm", "0.5", "--out", o],
            "--decomposition-skin-mm = 0.5",
        ),
        (
            vec![
                "run",
                "assets/bonded_beam.ron",
                "--decomposition",
                "bisection",
                "--out",
                o,
            ],
            "--decomposition = bisection",
        ),
    ] {
        let r = dembond(&args);
        let stderr = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
        assert!(!out.exists(), "{args:?} wrote {}", out.display());
    }
}

/// A two-value sweep on the quick preset writes one run per value and the table, and
/// λ = 1 is the quick cylinder's own result.
#[test]
fn quick_sweep_writes_its_table() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let r = dembond(&[
        "sweep",
        "--preset",
        "quick",
        "--quiet",
        "--parameter",
        "radius-multiplier",
        "--values",
        "0.8,1",
        "--out",
        out.to_str().unwrap(),
    ]);
    succeeded(&r);
    let table = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let rows: Vec<&str> = table.lines().collect();
    assert_eq!(rows.len(), 3, "{table}");
    assert!(rows[0].starts_with("parameter,value,peak_stress_pa"));
    let peak = |row: &str| row.split(',').nth(2).unwrap().parse::<f64>().unwrap();
    // A thinner bond is weaker (strength about λ²).
    assert!(peak(rows[1]) < peak(rows[2]));
    for d in ["radius_multiplier-0.8", "radius_multiplier-1"] {
        assert!(out.join(d).join("summary.json").exists(), "{d}");
    }
    assert!(out.join("sweep_peak.png").exists());
}

/// `dembond brazilian` loads at the preset's rate but at most 0.05 mm/ms (the default
/// preset's 0.3 mm/ms is not quasi-static on a disc), unless the rate is given.
#[test]
fn brazilian_rate_is_capped_unless_given() {
    let dir = tempfile::tempdir().unwrap();
    for (extra, expected) in [(vec![], 0.05), (vec!["--rate-mm-per-ms", "0.2"], 0.2)] {
        let out = dir.path().join(format!("b-{expected}"));
        let mut args = vec![
            "brazilian",
            "--preset",
            "quick",
            "--quiet",
            "--max-strain",
            "0.0002",
        ];
        args.extend(extra);
        args.extend(["--out", out.to_str().unwrap()]);
        let r = dembond(&args);
        succeeded(&r);
        let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
        let json: serde_json::Value = serde_json::from_str(&summary).unwrap();
        assert_eq!(json["test"]["loading_rate_m_s"].as_f64(), Some(expected));
        assert_eq!(json["test"]["loading"].as_str(), Some("Brazilian"));
    }
}

/// `--pair-source` changes how the candidate pairs are listed, never what is listed:
/// the quick cylinder writes the same stress–strain bytes with rapier's broad phase,
/// the BVH and the grid, its summary names the source, and its checkpoint loads with
/// that source (made once, not rapier's first).
#[test]
fn a_lab_test_gives_the_same_curve_with_any_pair_source() {
    let dir = tempfile::tempdir().unwrap();
    let mut curves = Vec::new();
    for src in ["rapier", "bvh", "grid"] {
        let out = dir.path().join(src);
        let r = dembond(&[
            "cylinder",
            "--preset",
            "quick",
            "--quiet",
            "--pair-source",
            src,
            "--checkpoint-every-steps",
            "200",
            "--out",
            out.to_str().unwrap(),
        ]);
        succeeded(&r);
        let (w, _) = dembond::lab::cylinder_checkpoint::load(&out).unwrap();
        assert_eq!(format!("{:?}", w.pair_source()).to_lowercase(), src);
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        let named = summary["test"]["pair_source"]
            .as_str()
            .unwrap()
            .to_lowercase();
        assert_eq!(named, src);
        assert!(summary["broken_bonds_shear"].as_u64().unwrap() > 0);
        curves.push(std::fs::read(out.join("stress_strain.csv")).unwrap());
    }
    assert!(curves[0].len() > 1000);
    assert!(curves[1] == curves[0], "bvh's curve differs from rapier's");
    assert!(curves[2] == curves[0], "grid's curve differs from rapier's");
    let bad = dembond(&["cylinder", "--preset", "quick", "--pair-source", "octree"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("octree"));
}

/// A bad `DEMBOND_SWEEP` (the one-thread sweep's switch, docs/performance.md) is
/// refused by name before anything runs.
#[test]
fn a_bad_sweep_switch_is_refused_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    for v in ["0", "on", "-5"] {
        let r = Command::new(env!("CARGO_BIN_EXE_dembond"))
            .args(["cylinder", "--out", out.to_str().unwrap()])
            .env("DEMBOND_SWEEP", v)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(1), "{err}");
        assert!(err.contains(&format!("DEMBOND_SWEEP = {v}")), "{err}");
        assert!(!out.exists(), "DEMBOND_SWEEP={v} wrote {}", out.display());
    }
}
