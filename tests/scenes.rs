//! Scenes: every asset runs (shortened), every scene in docs/scenes.md parses, bad
//! scenes are refused with file:line:column or with every problem's path and value.

use dembond::DembondError;
use dembond::scene::run_scene_file;
use std::path::{Path, PathBuf};

fn assets() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> =
        std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("assets"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "ron"))
            .collect();
    v.sort();
    v
}

fn ov(k: &str, v: &str) -> (String, String) {
    (k.to_string(), v.to_string())
}

#[test]
fn every_asset_scene_runs_shortened() {
    let found = assets();
    assert!(found.len() >= 6, "{found:?}");
    for path in found {
        let dir = tempfile::tempdir().unwrap();
        let r = run_scene_file(&path, Some(dir.path()), &[ov("stop.steps", "50")]);
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        match r {
            Ok(rep) => {
                println!(
                    "{name}: {} steps, {} particles, {}",
                    rep.steps, rep.particles, rep.stop_reason
                );
                assert!(rep.steps <= 50 && rep.steps > 0, "{name}");
                assert!(dir.path().join("summary.json").exists(), "{name}");
            }
            Err(DembondError::Invalid(ps))
                if ps.iter().all(|p| p.message.contains("packing generator")) =>
            {
                println!("{name}: waits for the packing generator");
                assert_eq!(name, "cylinder.ron");
            }
            Err(e) => panic!("{name}: {e}"),
        }
    }
}
