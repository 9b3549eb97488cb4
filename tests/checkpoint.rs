//! Checkpoints: a world saved after N steps and resumed for N more ends with the same
//! bits as one that ran 2N steps; damaged checkpoints are refused with clear errors.

use dembond::DembondError;
use dembond::engine::bond::ParallelBond;
use dembond::engine::checkpoint::{self, FORMAT_VERSION, HEADER_LEN};
use dembond::engine::contact::ContactModel;
use dembond::engine::effects::Effects;
use dembond::engine::model::Material;
use dembond::engine::plates::{Plate, PlateMotion};
use dembond::engine::state::Vec3;
use dembond::engine::world::{ParticleSpec, World, WorldBuilder};
use dembond::pack::lattice::{SplitMix64, fcc_block};
use std::path::Path;

const N: u64 = 600;

/// A bonded FCC block with random velocities, gravity, rolling resistance, local
/// damping, a floor plate rising into it and weak bonds, so that bonds break, contacts
/// form with tangential and rolling history, and the pair list is rebuilt.
fn world() -> World {
    let r = 0.5e-3;
    let mut b = WorldBuilder::new();
    let m = b.material(Material::THESIS_CONCRETE);
    let steel = b.material(Material::STEEL);
    let mut rng = SplitMix64(11);
    for x in fcc_block(4, 4, 4, r) {
        let mut p = ParticleSpec::new(x, r, m);
        p.velocity = Vec3::new(rng.symmetric(), rng.symmetric(), rng.symmetric()) * 1.0;
        p.angular_velocity = Vec3::new(rng.symmetric(), rng.symmetric(), rng.symmetric()) * 100.0;
        b.particle(p);
    }
    b.plate(Plate::new(
        "floor",
        Vec3::new(3e-3, 3e-3, -1e-3 + 1e-6),
        Vec3::new(20e-3, 20e-3, 1e-3),
        PlateMotion::Velocity([0.0, 0.0, 5.0]),
        steel,
    ));
    b.bond = Some(ParallelBond {
        tensile_strength_pa: 20e6,
        shear_strength_pa: 10e6,
        ..ParallelBond::default()
    });
    b.law = ContactModel::default();
    b.effects = Effects {
        gravity: Some([0.0, 0.0, -9.81]),
        rolling_resistance: true,
        twisting_resistance: true,
        local_damping: Some(0.2),
        ..Effects::default()
    };
    // About the step the scene was written for (0.5 of the Gershgorin bound), so the
    // floor still touches the block at the end.
    b.time_step = dembond::engine::world::TimeStep::Auto { safety: 0.3 };
    b.build().unwrap()
}

/// Every saved field of a world, as bytes (the checkpoint encoding is exact).
fn image(w: &World) -> Vec<u8> {
    checkpoint::encode(w, checkpoint::KIND_WORLD, &()).unwrap()
}

fn bits(w: &World) -> Vec<u64> {
    let s = &w.state();
    let mut out = Vec::new();
    for k in 0..w.len() {
        for c in 0..3 {
            out.push(s.position[k][c].to_bits());
            out.push(s.velocity[k][c].to_bits());
            out.push(s.angular_velocity[k][c].to_bits());
        }
    }
    for l in w.bonds().loads() {
        out.push(l.normal_force.to_bits());
        for c in 0..3 {
            out.push(l.shear_force[c].to_bits());
            out.push(l.bend_moment[c].to_bits());
        }
        out.push(l.twist_moment.to_bits());
    }
    for f in &w.bonds().broken {
        out.push(f.step);
        out.push(f.time_s.to_bits());
        out.push(f.sigma_max_pa.to_bits());
        out.push(((f.particles[0] as u64) << 32) | f.particles[1] as u64);
    }
    out.push(w.plates()[0].reaction.z.to_bits());
    out
}

#[test]
fn resumed_run_matches_uninterrupted_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("w.ckpt");

    let mut straight = world();
    straight.run(2 * N).unwrap();

    let mut first = world();
    first.run(N).unwrap();
    let broken_at_n = first.bonds().broken.len();
    let rebuilds_at_n = first.counters().pair_rebuilds;
    first.save_checkpoint(&path).unwrap();
    // The file, encoded straight to it, is the bytes of the encoding in memory.
    assert!(
        std::fs::read(&path).unwrap() == image(&first),
        "saved bytes differ"
    );
    drop(first);
    let mut resumed = World::load_checkpoint(&path).unwrap();
    // A loaded world saves to the same bytes it was loaded from.
    assert_eq!(image(&resumed), std::fs::read(&path).unwrap());
    resumed.run(N).unwrap();

    // The scene exercises what a checkpoint must carry: failures and rebuilds before
    // and after the checkpoint, contacts with history, plate contacts.
    assert!(broken_at_n > 0, "no bond broke before the checkpoint");
    assert!(
        straight.bonds().broken.len() > broken_at_n,
        "no bond broke after the checkpoint"
    );
    assert!(rebuilds_at_n >= 1 && straight.counters().pair_rebuilds > rebuilds_at_n);
    let c = straight.contacts();
    assert!(
        (0..c.pairs.len())
            .map(|k| c.history(k))
            .any(|h| h.tangential != Vec3::zeros() && h.rolling != Vec3::zeros())
    );
    assert!(straight.plate_contacts().touching_count() > 0);

    assert_eq!(bits(&straight), bits(&resumed));
    assert_eq!(straight.bonds().broken, resumed.bonds().broken);
    assert_eq!(straight.state().step, 2 * N);
    assert_eq!(resumed.state().step, 2 * N);
    // Everything else too: the whole saved image, counters included.
    assert!(image(&straight) == image(&resumed), "world images differ");
}

/// Saved and reloaded every 97 steps (so some reloads fall where a pair-list rebuild is
/// due, some right after one): still the same bits.
#[test]
fn chained_reloads_match_too() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("chain.ckpt");
    let mut straight = world();
    straight.run(2 * N).unwrap();
    let mut w = world();
    while w.state().step < 2 * N {
        w.run(97.min(2 * N - w.state().step)).unwrap();
        w.save_checkpoint(&path).unwrap();
        w = World::load_checkpoint(&path).unwrap();
    }
    assert!(image(&straight) == image(&w), "world images differ");
}

fn saved(dir: &Path) -> (std::path::PathBuf, Vec<u8>) {
    let path = dir.join("good.ckpt");
    let mut w = world();
    w.run(200).unwrap();
    w.save_checkpoint(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    (path, bytes)
}

fn refused(dir: &Path, name: &str, bytes: &[u8]) -> String {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    match World::load_checkpoint(&p) {
        Ok(_) => panic!("{name}: a damaged checkpoint was accepted"),
        Err(e) => {
            let msg = e.to_string();
            match &e {
                DembondError::Checkpoint { path, .. } => assert_eq!(path, &p),
                other => panic!("{name}: not a checkpoint error: {other:?}"),
            }
            assert!(
                msg.contains(&p.display().to_string()),
                "{name}: message lacks the path: {msg}"
            );
            msg
        }
    }
}

#[test]
fn truncated_checkpoints_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (_, bytes) = saved(dir.path());
    for cut in [
        0,
        5,
        HEADER_LEN - 1,
        HEADER_LEN,
        HEADER_LEN + 100,
        bytes.len() - 1,
    ] {
        let msg = refused(dir.path(), &format!("cut{cut}.ckpt"), &bytes[..cut]);
        assert!(msg.contains("truncated"), "cut at {cut}: {msg}");
    }
    let mut longer = bytes.clone();
    longer.extend_from_slice(b"junk");
    let msg = refused(dir.path(), "longer.ckpt", &longer);
    assert!(msg.contains("after the announced"), "{msg}");
    let missing = dir.path().join("missing.ckpt");
    let e = World::load_checkpoint(&missing).err().unwrap();
    assert!(matches!(e, DembondError::Checkpoint { .. }), "{e:?}");
}

#[test]
fn flipped_bytes_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (_, bytes) = saved(dir.path());
    // One flipped bit anywhere in the payload, at a spread of places.
    let n = bytes.len();
    for k in 0..40 {
        let at = HEADER_LEN + (n - HEADER_LEN - 1) * k / 39;
        let mut b = bytes.clone();
        b[at] ^= 1 << (k % 8);
        let msg = refused(dir.path(), &format!("flip{at}.ckpt"), &b);
        assert!(msg.contains("checksum mismatch"), "flip at {at}: {msg}");
    }
    // In the checksum itself.
    let mut b = bytes.clone();
    b[21] ^= 0x10;
    let msg = refused(dir.path(), "flipcrc.ckpt", &b);
    assert!(msg.contains("checksum mismatch"), "{msg}");
    // In the magic.
    let mut b = bytes.clone();
    b[2] ^= 0x01;
    let msg = refused(dir.path(), "flipmagic.ckpt", &b);
    assert!(msg.contains("not a dembond checkpoint"), "{msg}");
    // In the length.
    let mut b = bytes.clone();
    b[13] ^= 0x01;
    let msg = refused(dir.path(), "fliplen.ckpt", &b);
    assert!(
        msg.contains("truncated") || msg.contains("after the announced"),
        "{msg}"
    );
}

#[test]
fn other_format_versions_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (_, bytes) = saved(dir.path());
    for v in [0, FORMAT_VERSION + 1, u32::MAX] {
        let mut b = bytes.clone();
        b[8..12].copy_from_slice(&v.to_le_bytes());
        let msg = refused(dir.path(), &format!("v{v}.ckpt"), &b);
        assert!(
            msg.contains(&format!("format version {v}"))
                && msg.contains(&format!("reads version {FORMAT_VERSION}")),
            "{msg}"
        );
    }
}

/// A payload changed with its checksum recomputed (a file written by a buggy or
/// foreign writer) never panics: it either decodes into a consistent world or is
/// refused.
#[test]
fn forged_payloads_never_panic() {
    let dir = tempfile::tempdir().unwrap();
    let (path, bytes) = saved(dir.path());
    let n = bytes.len();
    let mut rng = SplitMix64(3);
    let mut refusals = 0;
    // 150 bytes anywhere (most of a payload is floats, where any byte decodes), then
    // each of the first 64 bytes of the payload (the kind, version and lengths) set
    // to 0xff, which no valid length or tag there has.
    let forged = (0..150)
        .map(|_| {
            let at = HEADER_LEN + (rng.next_u64() as usize) % (n - HEADER_LEN);
            (at, rng.next_u64() as u8)
        })
        .chain((0..64).map(|k| (HEADER_LEN + k, 0xff)))
        .collect::<Vec<_>>();
    for (at, value) in forged {
        let mut b = bytes.clone();
        b[at] = value;
        let crc = crc32(&b[HEADER_LEN..]);
        b[20..24].copy_from_slice(&crc.to_le_bytes());
        match checkpoint::decode(&path, &b, None, None) {
            Ok((mut w, _)) => {
                // A consistent world: it can at least take a step (or report a
                // non-finite state) without panicking.
                let _ = w.step();
            }
            Err(e) => {
                assert!(matches!(e, DembondError::Checkpoint { .. }), "{e:?}");
                refusals += 1;
            }
        }
    }
    assert!(refusals > 0);
}

/// CRC-32 (IEEE), bitwise, so the test does not trust the writer's implementation.
fn crc32(data: &[u8]) -> u32 {
    let mut c = 0xffff_ffffu32;
    for &b in data {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                (c >> 1) ^ 0xedb8_8320
            } else {
                c >> 1
            };
        }
    }
    !c
}

#[test]
fn a_run_checkpoint_is_not_taken_for_another_kind() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("w.ckpt");
    let w = world();
    w.save_checkpoint(&p).unwrap();
    let e = checkpoint::load_with::<u64>(&p, "cylinder").err().unwrap();
    let msg = e.to_string();
    assert!(
        msg.contains("\"world\" run") && msg.contains("\"cylinder\""),
        "{msg}"
    );
}

/// Presets written before the checkpoint fields existed still read, with checkpoints
/// every 10 minutes and not by steps.
#[test]
fn old_cylinder_presets_read_with_checkpoint_defaults() {
    use dembond::lab::cylinder::CylinderTest;
    let mut v = serde_json::to_value(CylinderTest::preset("quick").unwrap()).unwrap();
    let o = v.as_object_mut().unwrap();
    o.remove("checkpoint_every_steps").unwrap();
    o.remove("checkpoint_every_minutes").unwrap();
    let t: CylinderTest = serde_json::from_value(v).unwrap();
    assert_eq!(t.checkpoint_every_steps, 0);
    assert_eq!(t.checkpoint_every_minutes, 10.0);
    let ron_text = ron::to_string(&t).unwrap();
    let ron_old = ron_text
        .replace(",checkpoint_every_steps:0", "")
        .replace(",checkpoint_every_minutes:10.0", "");
    assert!(!ron_old.contains("checkpoint"), "{ron_old}");
    let t2: CylinderTest = ron::from_str(&ron_old).unwrap();
    assert_eq!(t2, t);
}
