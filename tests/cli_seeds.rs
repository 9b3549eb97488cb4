//! `dembond cylinder --seeds`: one run per seed in its own folder, and the statistics
//! over them in seeds_summary.json, consistent with each seed's summary.json.

use std::process::Command;

#[test]
fn cylinder_seeds_writes_one_folder_per_seed_and_their_statistics() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_dembond"))
        .args(["--threads", "1", "cylinder", "--preset", "quick", "--quiet"])
        .args(["--seeds", "3,5", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("over seeds [3, 5]"), "{stdout}");
    let read = |p: std::path::PathBuf| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap()
    };
    let st = read(dir.path().join("seeds_summary.json"));
    assert_eq!(st["seeds"], serde_json::json!([3, 5]));
    let mut peaks = Vec::new();
    for (k, seed) in [3u64, 5].iter().enumerate() {
        let s = read(dir.path().join(format!("seed-{seed}")).join("summary.json"));
        assert_eq!(s["test"]["seed"], serde_json::json!(seed));
        let p = s["peak_stress_pa"].as_f64().unwrap();
        assert_eq!(st["peak_stress_pa"]["values"][k].as_f64().unwrap(), p);
        peaks.push(p);
    }
    // Two different packings give two different specimens.
    assert_ne!(peaks[0], peaks[1]);
    let mean = st["peak_stress_pa"]["mean"].as_f64().unwrap();
    let sd = st["peak_stress_pa"]["sd"].as_f64().unwrap();
    assert!((mean - 0.5 * (peaks[0] + peaks[1])).abs() < 1e-6 * mean);
    assert!((sd - (peaks[0] - peaks[1]).abs() / 2f64.sqrt()).abs() < 1e-6 * mean);
}

#[test]
fn cylinder_seeds_conflicts_with_seed() {
    let out = Command::new(env!("CARGO_BIN_EXE_dembond"))
        .args(["cylinder", "--seeds", "1,2", "--seed", "3"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--seed"), "{err}");
}
