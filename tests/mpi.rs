//! The split world over MPI processes (feature `mpi`), where `mpirun` and the MPI
//! headers are installed (`apt-get install openmpi-bin libopenmpi-dev libclang-dev`;
//! skipped with a message otherwise): the bonded block with breaking bonds on 1, 2 and
//! 3 ranks gives the bits of one world; a 2-rank checkpoint resumes on 1 rank and a
//! 1-rank one on 3, bit for bit; the quick cylinder's stress–strain CSV on 2 and 3
//! ranks, in slabs and in boxes, is byte-identical to one process's (its crack
//! pictures and summary, read without a gather, too), and so are a
//! triaxial series', a calibration's trials and a scene run's records and frames (the
//! bonded beam) on 2 ranks.
//!
//! The MPI build is `dembond-mpi` beside the default build's `dembond` (the other
//! tests run that one meanwhile), sharing every dependency's build.

use crate::common;
use crate::vtk;

use std::path::{Path, PathBuf};
use std::process::Command;

/// Why the MPI tests cannot run here, if they cannot.
fn missing() -> Option<&'static str> {
    let runs = |cmd: &str, arg: &str| {
        Command::new(cmd)
            .arg(arg)
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if !runs("mpirun", "--version") {
        return Some("mpirun not found");
    }
    if !runs("mpicc", "--showme:version") && !runs("mpicc", "-show") {
        return Some("mpicc (the MPI headers and library) not found");
    }
    None
}

/// Builds the MPI binary (`dembond-mpi`) and example; their folder, the one this
/// test runs from (the default build's dependencies are reused, and its `dembond` is
/// left as it is).
fn build() -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    // target/release/deps/mpi-HASH → target/release.
    let release = std::env::current_exe()
        .unwrap()
        .parent()
        .and_then(Path::parent)
        .unwrap()
        .to_path_buf();
    let target = release.parent().unwrap();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .current_dir(root)
        .args([
            "build",
            "--release",
            "--features",
            "mpi",
            "--bin",
            "dembond-mpi",
        ])
        .args(["--example", "mpi_block", "--target-dir"])
        .arg(target)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "cargo build --features mpi failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    release
}

/// Asserts that each file `names` is the same bytes in `got` as in `want`.
fn same_files(got: &Path, want: &Path, names: &[&str], what: &str) {
    for f in names {
        let read = |d: &Path| std::fs::read(d.join(f)).unwrap();
        assert!(read(got) == read(want), "{f} {what} differs");
    }
}

/// Asserts that every frame one process wrote into `want/vtk` is, in `got/vtk`, a
/// `.pvtp` of one piece per rank (of `ranks`) whose pieces hold its arrays, particle
/// for particle by `id`; returns the number of frames.
fn frames_are_pieces(got: &Path, want: &Path, ranks: usize) -> usize {
    let text = |p: PathBuf| std::fs::read_to_string(&p).unwrap();
    let mut frames = 0;
    for e in std::fs::read_dir(want.join("vtk")).unwrap() {
        let name = e.unwrap().file_name().into_string().unwrap();
        let whole = vtk::read_vtp(&text(want.join("vtk").join(&name)));
        let index = name.replace(".vtp", ".pvtp");
        let sources = vtk::pvtp_sources(&text(got.join("vtk").join(&index)));
        assert_eq!(sources.len(), ranks, "{index}: one piece per rank");
        let pieces: Vec<vtk::Vtp> = sources
            .iter()
            .map(|s| vtk::read_vtp(&text(got.join("vtk").join(s))))
            .collect();
        vtk::assert_pieces_are_the_whole(&whole, &pieces, &format!("{ranks} ranks' {index}"));
        frames += 1;
    }
    frames
}

fn mpirun(ranks: usize, program: &Path, args: &[&str]) -> String {
    let out = Command::new("mpirun")
        .args(["--allow-run-as-root", "--oversubscribe", "-np"])
        .arg(ranks.to_string())
        .arg(program)
        .args(args)
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "mpirun -np {ranks} {program:?} {args:?}:\n{text}"
    );
    text
}

fn read_bits(path: &Path) -> Vec<u64> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| u64::from_str_radix(l, 16).unwrap())
        .collect()
}

#[test]
fn mpi_ranks_give_the_bits_of_one_world() {
    if let Some(why) = missing() {
        println!("skipped: {why} (apt-get install openmpi-bin libopenmpi-dev libclang-dev)");
        return;
    }
    let bin = build();
    let example = bin.join("examples").join("mpi_block");
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name);
    let s = |path: &Path| path.to_str().unwrap().to_string();

    // 1, 2, 3 ranks against one world.
    let steps = 6_000u64;
    let mut w = common::block();
    w.run(steps).unwrap();
    let serial = common::bits(&w);
    assert!(!w.bonds().broken.is_empty());
    for ranks in [1, 2, 3] {
        let out = p(&format!("bits-{ranks}"));
        let log = mpirun(ranks, &example, &[&steps.to_string(), &s(&out)]);
        println!("{}", log.trim());
        if ranks > 1 {
            assert!(
                !log.contains("(0 across ranks)"),
                "a bond across ranks must break: {log}"
            );
        }
        assert_eq!(
            read_bits(&out),
            serial,
            "{ranks} MPI ranks differ from one world"
        );
    }

    // Checkpoints across rank counts: 2 then 1, and 1 then 3.
    let half = 2_000u64;
    let mut w = common::block();
    w.run(2 * half).unwrap();
    let serial = common::bits(&w);
    let h = half.to_string();
    mpirun(
        2,
        &example,
        &[&h, &s(&p("x")), "--checkpoint-out", &s(&p("two.ckpt"))],
    );
    mpirun(
        1,
        &example,
        &[&h, &s(&p("two-then-one")), "--resume", &s(&p("two.ckpt"))],
    );
    assert_eq!(read_bits(&p("two-then-one")), serial, "2 ranks, then 1");
    mpirun(
        1,
        &example,
        &[&h, &s(&p("y")), "--checkpoint-out", &s(&p("one.ckpt"))],
    );
    mpirun(
        3,
        &example,
        &[&h, &s(&p("one-then-three")), "--resume", &s(&p("one.ckpt"))],
    );
    assert_eq!(read_bits(&p("one-then-three")), serial, "1 rank, then 3");

    // The quick cylinder through the command line.
    // A checkpoint every 2,000 steps, and the last one at the end: written by one
    // process, and by each rank its part without a gather.
    let one = p("cyl-1");
    let every = ["--checkpoint-every-steps", "2000", "--vtk-frames", "3"];
    let st = Command::new(env!("CARGO_BIN_EXE_dembond"))
        .args(["cylinder", "--preset", "quick", "--quiet", "--out"])
        .arg(&one)
        .args(every)
        .status()
        .unwrap();
    assert!(st.success());
    let want = std::fs::read(one.join("stress_strain.csv")).unwrap();
    // Slabs on 2 and 3 ranks, boxes by recursive bisection on 3, and slabs on 2 with
    // a decomposition skin a fifth of the default (a redistribution every few steps).
    for (ranks, layout, skin_mm) in [
        (2, "slabs", None),
        (3, "slabs", None),
        (3, "bisection", None),
        (2, "slabs", Some("0.05")),
    ] {
        let d = p(&format!(
            "cyl-{ranks}-{layout}-{}",
            skin_mm.unwrap_or("default")
        ));
        let dembond = bin.join("dembond-mpi");
        let mut args = vec![
            "--threads",
            "1",
            "cylinder",
            "--preset",
            "quick",
            "--decomposition",
            layout,
            "--quiet",
        ];
        if let Some(mm) = skin_mm {
            args.extend(["--decomposition-skin-mm", mm]);
        }
        args.extend(every);
        let out = s(&d);
        args.extend(["--out", &out]);
        mpirun(ranks, &dembond, &args);
        let got = std::fs::read(d.join("stress_strain.csv")).unwrap();
        assert!(
            got == want,
            "the quick cylinder's CSV on {ranks} ranks ({layout}) differs"
        );
        // The end of the run, read without a gather: the crack pictures are one
        // process's, byte for byte, and so are the summary's whole-world fields.
        same_files(
            &d,
            &one,
            &[
                "section_axial_displacement.svg",
                "section_lateral_displacement.svg",
                "broken_bonds_section.svg",
                "broken_bonds_projection.svg",
            ],
            &format!("on {ranks} ranks ({layout})"),
        );
        let summary = |d: &Path| -> serde_json::Value {
            serde_json::from_slice(&std::fs::read(d.join("summary.json")).unwrap()).unwrap()
        };
        let (sd, s1) = (summary(&d), summary(&one));
        for key in [
            "particles",
            "bonds",
            "mean_bond_coordination",
            "broken_bonds_tension",
            "broken_bonds_shear",
            "broken_bonds_by_height",
            "broken_bonds_near_plates_fraction",
            "bond_coordination_by_height",
            "contact_steps",
            "peak_stress_pa",
            "strain_at_peak",
        ] {
            assert_eq!(
                sd[key], s1[key],
                "summary's {key} on {ranks} ranks ({layout})"
            );
        }
        // Its frames, each rank's piece written without a gather, hold one process's.
        let frames = frames_are_pieces(&d, &one, ranks);
        assert!(frames >= 2, "a particle and a bond frame at least");
        let parts = std::fs::read_dir(d.join("checkpoint.parts"))
            .unwrap()
            .count();
        assert_eq!(parts, ranks, "one checkpoint part per rank");
        let (w, saved) = dembond::lab::cylinder_checkpoint::load(&d).unwrap();
        let (w1, saved1) = dembond::lab::cylinder_checkpoint::load(&one).unwrap();
        assert_eq!(saved.progress.step, saved1.progress.step);
        assert_eq!(
            common::bits(&w),
            common::bits(&w1),
            "the last checkpoint on {ranks} ranks ({layout}) holds another world"
        );
    }

    // A series through the command line: the triaxial test at 0 and 5 MPa, each run
    // split over 2 ranks (the confining stage too), as one process runs them.
    let dembond = bin.join("dembond-mpi");
    let series = ["triaxial", "--preset", "quick", "--confining-mpa", "0,5"];
    let one = p("tri-1");
    let st = Command::new(env!("CARGO_BIN_EXE_dembond"))
        .args(series)
        .args(["--quiet", "--out"])
        .arg(&one)
        .status()
        .unwrap();
    assert!(st.success());
    let two = p("tri-2");
    let mut args = vec!["--threads", "1"];
    args.extend(series);
    let two_s = s(&two);
    args.extend(["--quiet", "--out", &two_s]);
    mpirun(2, &dembond, &args);
    for dir in ["p-0-MPa", "p-5-MPa"] {
        let file = |d: &Path| std::fs::read(d.join(dir).join("stress_strain.csv")).unwrap();
        assert!(
            file(&one) == file(&two),
            "the triaxial test's CSV at {dir} on 2 ranks differs"
        );
    }

    // A calibration: every trial split over 2 ranks measures what one process does,
    // so the trials (and their knobs) are the same.
    let cal = [
        "calibrate",
        "--preset",
        "quick",
        "--strength-mpa",
        "50",
        "--max-trials",
        "2",
        "--max-passes",
        "1",
        "--small-height-mm",
        "24",
        "--small-radius-mm",
        "8",
        "--out",
    ];
    let trials = |d: &Path| -> Vec<serde_json::Value> {
        std::fs::read_to_string(d.join("trials.jsonl"))
            .unwrap()
            .lines()
            .map(|l| {
                let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
                v.as_object_mut().unwrap().remove("wall_s");
                v
            })
            .collect()
    };
    let one = p("cal-1");
    let st = Command::new(env!("CARGO_BIN_EXE_dembond"))
        .args(cal)
        .arg(&one)
        .status()
        .unwrap();
    assert!(st.success());
    let two = p("cal-2");
    let mut args = vec!["--threads", "1"];
    args.extend(cal);
    let two_s = s(&two);
    args.push(&two_s);
    mpirun(2, &dembond, &args);
    let (a, b) = (trials(&one), trials(&two));
    assert_eq!(a.len(), 3, "two small trials and the full one");
    assert_eq!(a, b, "the calibration's trials on 2 ranks differ");

    // A scene file: the bonded beam to its 20th broken bond, split over 2 ranks,
    // writes the records and frames one process writes.
    let beam = ["run", "assets/bonded_beam.ron", "--out"];
    let one = p("beam-1");
    let st = Command::new(env!("CARGO_BIN_EXE_dembond"))
        .args(beam)
        .arg(&one)
        .status()
        .unwrap();
    assert!(st.success());
    let two = p("beam-2");
    let mut args = vec!["--threads", "1"];
    args.extend(beam);
    let two_s = s(&two);
    args.push(&two_s);
    mpirun(2, &dembond, &args);
    same_files(
        &two,
        &one,
        &["energies.csv", "plates.csv"],
        "of the beam on 2 ranks",
    );
    // Every frame, the last one at step 69,359 too, in pieces.
    let frames = frames_are_pieces(&two, &one, 2);
    assert!(
        frames >= 2,
        "the beam's last particle and bond frames at least"
    );
    // Rank 0 hands the scene out before it builds its world and claims the folder:
    // when the claim fails (the folder holds a run, no --overwrite) every rank stops
    // with an error, none waits for it.
    let out = Command::new("timeout")
        .args([
            "120",
            "mpirun",
            "--allow-run-as-root",
            "--oversubscribe",
            "-np",
            "2",
        ])
        .arg(&dembond)
        .args(&args)
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert_ne!(out.status.code(), Some(124), "the ranks hung:\n{text}");
    assert!(!out.status.success(), "ran into a used folder:\n{text}");
    assert!(text.contains("--out"), "the error names --out:\n{text}");
}
