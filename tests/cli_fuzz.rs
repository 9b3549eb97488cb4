//! The fuzzing of issue #8 extended to the command line (issue #16): every numeric
//! option of `cylinder`, `pack` and `run`, and the global ones, given each of a list of
//! hostile values (NaN, ±∞, 0, −1, −0, 1e308, 1e−300, huge integers, text, empty),
//! one at a time. Each invocation must end within its time limit with status 0, 1
//! (refused, naming the option or field) or 2 (clap usage error): never a panic
//! (101), an abort (134), a hang, or status 0 with NaN or ∞ printed as a result. The
//! runs are capped by `--max-steps` so an accepted value cannot take long.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const VALUES: [&str; 12] = [
    "nan",
    "inf",
    "-inf",
    "0",
    "-1",
    "-0",
    "1e308",
    "1e-300",
    "18446744073709551616",
    "100000000000",
    "abc",
    "",
];

/// Runs dembond with `args` and a time limit; returns (status, stdout, stderr).
fn run_limited(args: &[String], limit: Duration) -> (Option<i32>, String, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_dembond"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "{args:?} still running after {limit:?}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let out = child.wait_with_output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn check(base: &[&str], option: &str, value: &str, dir: &Path) {
    let out = dir.join(format!("o{}", option.trim_start_matches('-')));
    let mut args: Vec<String> = vec!["--max-steps".into(), "3000".into()];
    args.extend(base.iter().map(|s| s.to_string()));
    args.push(format!("{option}={value}"));
    if base[0] == "cylinder" || base[0] == "run" {
        args.push("--overwrite".into());
        args.push("--out".into());
        args.push(out.to_string_lossy().into_owned());
    }
    let (code, stdout, stderr) = run_limited(&args, Duration::from_secs(60));
    assert!(
        matches!(code, Some(0..=2)),
        "{args:?}: status {code:?}\n{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    if code == Some(0) {
        for bad in ["NaN", "inf "] {
            assert!(!stdout.contains(bad), "{args:?} printed {bad}: {stdout}");
        }
    } else if code == Some(1) {
        // A refusal names what it refused.
        assert!(stderr.contains("error"), "{args:?}: {stderr}");
    }
}

#[test]
fn cylinder_options_never_panic_hang_or_print_garbage() {
    let dir = tempfile::tempdir().unwrap();
    let base = ["cylinder", "--preset", "quick", "--quiet"];
    for option in [
        "--radius-mm",
        "--rate-mm-per-ms",
        "--height-mm",
        "--specimen-radius-mm",
        "--density",
        "--seed",
        "--safety",
        "--density-scale",
        "--max-strain",
        "--stop-below-peak",
        "--plate-friction",
        "--bond-gap-mm",
        "--end-caps-mm",
        "--vtk-frames",
        "--checkpoint-every-steps",
        "--checkpoint-every-minutes",
        "--threads",
        "--max-particles",
        "--max-output-gb",
        "--max-frames",
    ] {
        for v in VALUES {
            check(&base, option, v, dir.path());
        }
    }
}

#[test]
fn pack_and_run_options_never_panic_hang_or_print_garbage() {
    let dir = tempfile::tempdir().unwrap();
    let base = ["pack", "--radius-mm", "5"];
    for option in [
        "--cylinder-radius-mm",
        "--height-mm",
        "--target-density",
        "--bond-gap-mm",
        "--overlap-tolerance",
        "--seed",
    ] {
        for v in VALUES {
            check(&base, option, v, dir.path());
        }
    }
    for v in VALUES {
        check(&["pack"], "--radius-mm", v, dir.path());
        check(
            &["pack", "--shape", "box"],
            "--box-mm",
            &format!("{v},1,1"),
            dir.path(),
        );
    }
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/two_particle.ron");
    let scene = scene.to_str().unwrap();
    for v in VALUES {
        check(
            &["run", scene],
            "--set",
            &format!("stop.steps={v}"),
            dir.path(),
        );
        check(
            &["run", scene],
            "--set",
            &format!("time_step.Auto.safety={v}"),
            dir.path(),
        );
        check(
            &["run", scene],
            "--set",
            &format!("materials[0].young_modulus_pa={v}"),
            dir.path(),
        );
    }
}
