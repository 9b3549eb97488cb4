//! A world split over 1, 2 and 3 ranks (threads of this process, `ThreadComm`) gives
//! the same bits as the unsplit world: a bonded block with breaking bonds pressed by a
//! rising plate, its particles redistributed as they drift; a gathered world resumes
//! on one rank and a checkpoint of one on two, bit for bit.

use crate::common;
use crate::vtk;

use common::{bits, block, split_options, unstable_block};
use dembond::dist::{Comm, DistOptions, DistWorld, Layout, ThreadComm};
use dembond::engine::world::World;

struct Split {
    bits: Vec<u64>,
    broken: usize,
    across: u64,
    redistributions: u64,
    ghosts: usize,
    /// Ranks each rank exchanges ghosts with at the end.
    peers: Vec<usize>,
    /// Steps each rank overlapped its ghost update with.
    overlapped: Vec<u64>,
}

/// `world()` on `ranks` thread ranks for `steps` steps, gathered.
fn split_run(ranks: usize, steps: u64, world: fn() -> World, opts: DistOptions) -> Split {
    std::thread::scope(|s| {
        let hs: Vec<_> = ThreadComm::group(ranks)
            .into_iter()
            .map(|c| {
                let opts = opts.clone();
                s.spawn(move || {
                    let rank = c.rank();
                    let mut d = DistWorld::new(world(), c, opts).unwrap();
                    d.run(steps).unwrap();
                    let (_, across) = d.failure_counts();
                    let loads = d.balance();
                    let redistributions = d.redistributions();
                    let g = d.gather().unwrap();
                    assert_eq!(g.is_some(), rank == 0);
                    g.map(|g| Split {
                        bits: bits(&g),
                        broken: g.bonds().broken.len(),
                        across,
                        redistributions,
                        ghosts: loads.iter().map(|l| l.ghosts).sum(),
                        peers: loads.iter().map(|l| l.ghost_peers).collect(),
                        overlapped: loads.iter().map(|l| l.overlapped_steps).collect(),
                    })
                })
            })
            .collect();
        hs.into_iter()
            .filter_map(|h| h.join().unwrap())
            .next()
            .unwrap()
    })
}

const STEPS: u64 = 6_000;

#[test]
fn one_two_and_three_ranks_give_the_bits_of_one_world() {
    let mut w = block();
    w.run(STEPS).unwrap();
    let serial = bits(&w);
    let broken = w.bonds().broken.len();
    assert!(broken > 0, "the scene must break bonds");
    let opts = split_options();
    for ranks in [1, 2, 3] {
        let s = split_run(ranks, STEPS, block, opts.clone());
        println!(
            "{ranks} ranks: {} failures ({} across ranks), {} redistributions, {} ghosts, ghost peers {:?}",
            s.broken, s.across, s.redistributions, s.ghosts, s.peers
        );
        assert_eq!(s.broken, broken);
        assert!(s.redistributions > 1, "the run must redistribute");
        if ranks > 1 {
            assert!(s.ghosts > 0);
            assert!(s.across > 0, "a bond across ranks must break");
        }
        if ranks == 3 {
            // Slabs thicker than the ghost reach: the end ranks exchange ghosts with
            // the middle one only, not with each other.
            assert_eq!(s.peers, [1, 2, 1]);
        }
        assert_eq!(s.bits.len(), serial.len());
        let first = s.bits.iter().zip(&serial).position(|(a, b)| a != b);
        assert_eq!(first, None, "{ranks} ranks differ from one world");
    }
}

/// Each step's ghost update travelling while the next step computes the bonds and
/// contacts that need no ghost (the default) gives the bits of the blocking update,
/// and of one world, whether every rank is every other's neighbour or not: the halves
/// write each pair's own slot, and what the update's header decides one step late
/// (redistributions, with a margin) does not change a sum.
#[test]
fn the_overlapped_ghost_update_gives_the_bits_of_the_blocking_one() {
    let mut w = block();
    w.run(STEPS).unwrap();
    let serial = bits(&w);
    // Two ranks, each the other's neighbour: one message to each, header included.
    // Four slabs across the floor plate: the end slabs are not neighbours, so the
    // headers are all-gathered and every rank's plate entries go to every other.
    for (ranks, overlap) in [(2, true), (2, false), (4, true)] {
        let opts = DistOptions {
            overlap,
            ..split_options()
        };
        let s = split_run(ranks, STEPS, block, opts);
        println!(
            "{ranks} ranks, overlap {overlap}: overlapped steps {:?}, {} redistributions, ghost peers {:?}",
            s.overlapped, s.redistributions, s.peers
        );
        if ranks == 4 {
            assert!(
                s.peers.iter().any(|&p| p < ranks - 1),
                "some rank must not be every other's neighbour: {:?}",
                s.peers
            );
        }
        if overlap {
            // The steps that rebuild a pair list or follow a redistribution settle
            // first; most steps overlap.
            assert!(
                s.overlapped.iter().all(|&n| n > STEPS / 2),
                "{:?}",
                s.overlapped
            );
        } else {
            assert_eq!(s.overlapped, [0, 0]);
        }
        assert!(s.redistributions > 1, "the run must redistribute");
        let first = s.bits.iter().zip(&serial).position(|(a, b)| a != b);
        assert_eq!(
            first, None,
            "overlap {overlap}: {ranks} ranks differ from one world"
        );
    }
}

/// The same for contacts: the granular drop settling on its floor, split across its
/// height, where touching contacts cross the boundary (the bonded block's cross it
/// as bonds).
#[test]
fn the_overlapped_ghost_update_gives_the_bits_of_one_world_for_contacts_too() {
    let scene =
        dembond::scene::load_scene(std::path::Path::new("assets/granular_drop.ron")).unwrap();
    let world = || dembond::scene::build_world(&scene, std::path::Path::new("assets")).unwrap();
    const DROP_STEPS: u64 = 35_000;
    let mut w = world();
    w.run(DROP_STEPS).unwrap();
    let serial = bits(&w);
    let touching = dembond::scene::run::touching_contacts(&w);
    assert!(
        touching > 50,
        "the drop must settle into contacts ({touching})"
    );
    let got: Vec<Option<(Vec<u64>, Vec<u64>)>> = std::thread::scope(|s| {
        let hs: Vec<_> = ThreadComm::group(2)
            .into_iter()
            .map(|c| {
                let w = world();
                s.spawn(move || {
                    let mut d = DistWorld::new(w, c, DistOptions::default()).unwrap();
                    d.run(DROP_STEPS).unwrap();
                    let overlapped = d.balance().iter().map(|l| l.overlapped_steps).collect();
                    d.gather().unwrap().map(|g| (bits(&g), overlapped))
                })
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let (split, overlapped) = got.into_iter().flatten().next().unwrap();
    println!("{touching} contacts touching; overlapped steps {overlapped:?}");
    assert!(
        overlapped.iter().all(|&n| n > DROP_STEPS / 2),
        "{overlapped:?}"
    );
    let first = split.iter().zip(&serial).position(|(a, b)| a != b);
    assert_eq!(first, None, "two ranks differ from one world");
}

/// Recursive bisection on 2, 3 and 4 ranks gives the bits of one world too: the
/// decomposition changes who computes what, never the sums.
#[test]
fn bisection_on_two_three_and_four_ranks_gives_the_bits_of_one_world() {
    let mut w = block();
    w.run(STEPS).unwrap();
    let serial = bits(&w);
    let opts = DistOptions {
        layout: Layout::Bisection,
        ..split_options()
    };
    for ranks in [2, 3, 4] {
        let s = split_run(ranks, STEPS, block, opts.clone());
        println!(
            "bisection, {ranks} ranks: {} failures ({} across ranks), {} redistributions, {} ghosts, ghost peers {:?}",
            s.broken, s.across, s.redistributions, s.ghosts, s.peers
        );
        assert!(s.redistributions > 1 && s.ghosts > 0 && s.across > 0);
        let first = s.bits.iter().zip(&serial).position(|(a, b)| a != b);
        assert_eq!(s.bits.len(), serial.len());
        assert_eq!(first, None, "{ranks} ranks differ from one world");
    }
}

/// Two ranks run the first half, their world is gathered into a checkpoint, and one
/// rank runs the second half from it; then the other way round, a checkpoint of one
/// rank resumed on three. Both end with the bits of one uninterrupted world.
#[test]
fn checkpoints_resume_on_another_rank_count() {
    let half = 2_000;
    let mut w = block();
    w.run(2 * half).unwrap();
    let serial = bits(&w);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("two_ranks.ckpt");
    let opts = split_options();
    std::thread::scope(|s| {
        for c in ThreadComm::group(2) {
            let (opts, path) = (opts.clone(), path.clone());
            s.spawn(move || {
                let mut d = DistWorld::new(block(), c, opts).unwrap();
                d.run(half).unwrap();
                if let Some(g) = d.gather().unwrap() {
                    g.save_checkpoint(&path).unwrap();
                }
            });
        }
    });
    let mut one = World::load_checkpoint(&path).unwrap();
    assert_eq!(one.state().step, half);
    one.run(half).unwrap();
    assert_eq!(
        bits(&one),
        serial,
        "two ranks, then one, differ from one world"
    );

    let mut first = block();
    first.run(half).unwrap();
    let path = dir.path().join("one_rank.ckpt");
    first.save_checkpoint(&path).unwrap();
    for shares in [false, true] {
        let resumed = resumed_on(3, &path, half, &opts, shares);
        assert_eq!(
            resumed, serial,
            "one rank, then three (shares: {shares}), differ from one world"
        );
    }
}

/// The bits after the checkpoint at `path` (either kind) runs `steps` more steps split
/// over `ranks` ranks: each rank loads the whole world and splits it, or (`shares`)
/// reads only its share of the checkpoint (`dist::load_split`).
fn resumed_on(
    ranks: usize,
    path: &std::path::Path,
    steps: u64,
    opts: &DistOptions,
    shares: bool,
) -> Vec<u64> {
    std::thread::scope(|s| {
        let hs: Vec<_> = ThreadComm::group(ranks)
            .into_iter()
            .map(|c| {
                let opts = opts.clone();
                s.spawn(move || {
                    let mut d = if shares {
                        dembond::dist::load_split(path, c, opts).unwrap()
                    } else {
                        let w = dembond::dist::load_checkpoint(path).unwrap();
                        DistWorld::new(w, c, opts).unwrap()
                    };
                    d.run(steps).unwrap();
                    d.gather().unwrap().map(|g| bits(&g))
                })
            })
            .collect();
        hs.into_iter()
            .filter_map(|h| h.join().unwrap())
            .next()
            .unwrap()
    })
}

/// Two ranks write checkpoints without gathering the world: one part file each and a
/// manifest that holds no particles. A later checkpoint replaces the earlier one's
/// parts; the last resumes on one rank and on three with the bits of one uninterrupted
/// world. `World::load_checkpoint` refuses the manifest naming the function that
/// reads it; a damaged or missing part file is refused, naming it.
#[test]
fn split_checkpoints_are_written_by_every_rank_and_resume_on_any_rank_count() {
    use dembond::engine::checkpoint::KIND_WORLD;
    let half = 2_000;
    let mut w = block();
    w.run(half).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let whole_file = dir.path().join("one_world.ckpt");
    w.save_checkpoint(&whole_file).unwrap();
    w.run(half).unwrap();
    let serial = bits(&w);
    let path = dir.path().join("split.ckpt");
    let opts = split_options();
    std::thread::scope(|s| {
        for c in ThreadComm::group(2) {
            let (opts, path) = (opts.clone(), path.clone());
            s.spawn(move || {
                let mut d = DistWorld::new(block(), c, opts).unwrap();
                d.run(half - 700).unwrap();
                d.save_checkpoint(&path, KIND_WORLD, &[]).unwrap();
                d.run(700).unwrap();
                d.save_checkpoint(&path, KIND_WORLD, &[]).unwrap();
            });
        }
    });
    let parts_dir = dir.path().join("split.parts");
    let mut parts: Vec<String> = std::fs::read_dir(&parts_dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    parts.sort();
    assert_eq!(
        parts,
        [
            "step-000000002000.rank-0-of-2.bin",
            "step-000000002000.rank-1-of-2.bin"
        ],
        "the parts of the last checkpoint only"
    );
    // The manifest holds no particle: a small fraction of a one-world checkpoint.
    let (manifest, whole) = (
        std::fs::metadata(&path).unwrap().len(),
        std::fs::metadata(&whole_file).unwrap().len(),
    );
    assert!(
        manifest * 20 < whole,
        "manifest {manifest} B, whole world {whole} B"
    );
    let e = World::load_checkpoint(&path).err().unwrap().to_string();
    assert!(e.contains("dist::load_checkpoint"), "{e}");

    let mut one = dembond::dist::load_checkpoint(&path).unwrap();
    assert_eq!(one.state().step, half);
    one.run(half).unwrap();
    assert_eq!(
        bits(&one),
        serial,
        "two ranks, then one, differ from one world"
    );
    let resumed = resumed_on(3, &path, half, &opts, false);
    assert_eq!(
        resumed, serial,
        "two ranks, then three, differ from one world"
    );
    // Each rank reading only its share of the parts (none on some of four ranks).
    for ranks in [1, 2, 3, 4] {
        let resumed = resumed_on(ranks, &path, half, &opts, true);
        assert_eq!(
            resumed, serial,
            "two ranks, then {ranks} reading their shares, differ from one world"
        );
    }

    // A part file that is not the one the manifest lists, then one that is gone.
    let part = parts_dir.join(&parts[1]);
    let mut bytes = std::fs::read(&part).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 1;
    std::fs::write(&part, &bytes).unwrap();
    let e = dembond::dist::load_checkpoint(&path)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains(&parts[1]) && e.contains("the manifest"), "{e}");
    // Split: the rank reading the damaged part names it, the other names that rank.
    let errors: Vec<String> = std::thread::scope(|s| {
        let hs: Vec<_> = ThreadComm::group(2)
            .into_iter()
            .map(|c| {
                let (opts, path) = (opts.clone(), path.clone());
                s.spawn(move || {
                    dembond::dist::load_split(&path, c, opts)
                        .err()
                        .unwrap()
                        .to_string()
                })
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert!(errors[1].contains(&parts[1]), "{}", errors[1]);
    assert!(errors[0].contains("rank 1 could not read"), "{}", errors[0]);
    std::fs::remove_file(&part).unwrap();
    let e = dembond::dist::load_checkpoint(&path)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains(&parts[1]) && e.contains("cannot be read"), "{e}");
}

/// A rank whose step fails stops every rank, each with an error, none hanging.
#[test]
fn a_failing_rank_stops_them_all() {
    let opts = DistOptions {
        axis: 0,
        ..DistOptions::default()
    };
    let errors: Vec<String> = std::thread::scope(|s| {
        let hs: Vec<_> = ThreadComm::group(2)
            .into_iter()
            .map(|c| {
                let opts = opts.clone();
                s.spawn(move || {
                    let mut d = DistWorld::new(block(), c, opts).unwrap();
                    d.run(10).unwrap();
                    if d.rank() == 1 {
                        // A non-finite velocity set on one rank's particle.
                        let k = (0..d.local().len()).find(|&k| d.owns(k)).unwrap();
                        d.local_mut().state_mut().velocity[k].x = f64::NAN;
                    }
                    d.run(10).unwrap_err().to_string()
                })
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    println!("{errors:?}");
    assert!(errors[1].contains("velocity"), "{}", errors[1]);
    assert!(errors[0].contains("another rank"), "{}", errors[0]);
}

/// The check (and step) that stops `w` first, within 2,000 steps.
fn first_error(mut step: impl FnMut() -> dembond::Result<()>) -> (String, u64) {
    for _ in 0..2_000 {
        if let Err(e) = step() {
            return match e {
                dembond::DembondError::PhysicsCheck { check, step, .. } => {
                    (check.to_string(), step)
                }
                e => (e.to_string(), 0),
            };
        }
    }
    panic!("no error in 2,000 steps");
}

/// A blow-up is named by the energy-growth check at the same step in one world and on
/// every rank of a split one: each part sees only part of the energy, so the check
/// runs on the sums over every rank.
#[test]
fn the_energy_check_stops_a_split_blow_up_where_it_stops_one_world() {
    let mut w = unstable_block();
    let one = first_error(|| w.step());
    println!("one world: {one:?}");
    assert_eq!(one.0, "energy_growth");
    for ranks in [2, 3] {
        let got: Vec<(String, u64)> = std::thread::scope(|s| {
            let hs: Vec<_> = ThreadComm::group(ranks)
                .into_iter()
                .map(|c| {
                    s.spawn(move || {
                        let mut d = DistWorld::new(unstable_block(), c, split_options()).unwrap();
                        first_error(|| d.step())
                    })
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        println!("{ranks} ranks: {got:?}");
        for g in &got {
            assert_eq!(g, &one, "{ranks} ranks");
        }
    }
    // Run in one call, the two ranks overlap their ghost updates and learn the sums a
    // step late: the check still names the step it is of.
    let got: Vec<(String, u64)> = std::thread::scope(|s| {
        let hs: Vec<_> = ThreadComm::group(2)
            .into_iter()
            .map(|c| {
                s.spawn(move || {
                    let mut d = DistWorld::new(unstable_block(), c, split_options()).unwrap();
                    let mut once = Some(());
                    first_error(|| match once.take() {
                        Some(()) => d.run(2_000),
                        None => Ok(()),
                    })
                })
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    println!("2 ranks in one run: {got:?}");
    for g in &got {
        assert_eq!(g, &one, "2 ranks in one run");
    }
}

/// The block handed out by rank 0 ([`DistWorld::from_root`]: the other ranks never
/// hold it) steps as the block every rank holds ([`DistWorld::new`]) and as one world:
/// the same bits on 2 and 3 ranks, slabs and bisection, with bonds breaking; each rank
/// other than 0 holds only its part (owned particles and ghosts, fewer than the whole).
#[test]
fn a_world_handed_out_by_rank_zero_steps_as_one_world() {
    let steps = 3_000;
    let mut w = block();
    w.run(steps).unwrap();
    let one = bits(&w);
    let broken = w.bonds().broken.len();
    assert!(broken > 0, "the block must break bonds in {steps} steps");
    let n = w.len();
    for layout in [Layout::Slabs, Layout::Bisection] {
        for ranks in [2, 3] {
            let opts = DistOptions {
                layout,
                ..split_options()
            };
            let got = std::thread::scope(|sc| {
                let hs: Vec<_> = ThreadComm::group(ranks)
                    .into_iter()
                    .map(|c| {
                        let opts = opts.clone();
                        sc.spawn(move || {
                            let rank = c.rank();
                            let world = Ok((rank == 0).then(block));
                            let mut d = DistWorld::from_root(world, c, opts).unwrap();
                            assert_eq!(d.global_len(), n);
                            let held = d.local().len();
                            d.run(steps).unwrap();
                            let g = d.gather().unwrap();
                            (held, g.map(|g| (bits(&g), g.bonds().broken.len())))
                        })
                    })
                    .collect();
                hs.into_iter()
                    .map(|h| h.join().unwrap())
                    .collect::<Vec<_>>()
            });
            let held: Vec<usize> = got.iter().map(|g| g.0).collect();
            println!("{layout:?}, {ranks} ranks: particles held at the start {held:?} of {n}");
            assert!(held.iter().all(|&h| h > 0 && h < n), "{held:?} of {n}");
            let (b, k) = got.into_iter().find_map(|g| g.1).unwrap();
            assert_eq!(k, broken, "{layout:?}, {ranks} ranks: bonds broken");
            assert!(
                b == one,
                "{layout:?}, {ranks} ranks: bits differ from one world"
            );
        }
    }
}

/// A rank 0 that could not make its world: every rank returns an error, none runs.
#[test]
fn a_world_rank_zero_could_not_make_fails_on_every_rank() {
    let errs = std::thread::scope(|sc| {
        let hs: Vec<_> = ThreadComm::group(3)
            .into_iter()
            .map(|c| {
                sc.spawn(move || {
                    let world = if c.rank() == 0 {
                        Err(dembond::DembondError::Other("no packing".into()))
                    } else {
                        Ok(None)
                    };
                    DistWorld::from_root(world, c, split_options())
                        .err()
                        .map(|e| e.to_string())
                })
            })
            .collect();
        hs.into_iter()
            .map(|h| h.join().unwrap())
            .collect::<Vec<_>>()
    });
    assert_eq!(
        errs[0].as_deref(),
        Some("no packing"),
        "rank 0 returns its own"
    );
    for e in &errs[1..] {
        assert!(e.as_deref().is_some_and(|e| e.contains("rank 0")), "{e:?}");
    }
}

#[test]
fn bad_options_are_refused_naming_the_field() {
    let e = DistWorld::new(
        block(),
        dembond::dist::SingleRank,
        DistOptions {
            axis: 3,
            decomposition_skin_m: Some(-1.0),
            ..DistOptions::default()
        },
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("decomposition.axis") && e.contains('3'), "{e}");
    assert!(
        e.contains("decomposition.skin_m") && e.contains("-1"),
        "{e}"
    );
}

/// An observer that keeps nothing.
struct Quiet;
impl dembond::lab::cylinder::Observer for Quiet {}

fn record_bits(r: &dembond::lab::cylinder::Record) -> Vec<u64> {
    vec![
        r.time_s.to_bits(),
        r.axial_strain.to_bits(),
        r.stress_pa.to_bits(),
        r.stress_bottom_pa.to_bits(),
        r.radial_strain.to_bits(),
        r.gauge_axial_strain.to_bits(),
        r.radial_strain_surface.to_bits(),
        r.volumetric_strain.to_bits(),
        r.broken_tension as u64,
        r.broken_shear as u64,
        r.kinetic_energy_j.to_bits(),
        r.plate_work_j.to_bits(),
    ]
}

/// The quick cylinder (about 1.2k particles, to 70 % past its peak) on 2 and 3 ranks:
/// every record of the stress–strain curve, the peak and the broken bonds are those of
/// the run on one world, bit for bit.
#[test]
fn quick_cylinder_on_two_and_three_ranks_records_what_one_world_does() {
    use dembond::lab::cylinder::{self, CylinderTest};
    use dembond::lab::cylinder_checkpoint as ckpt;
    let mut t = CylinderTest::preset("quick").unwrap();
    // A checkpoint is due every 1,500 steps; only the 2-rank run's rank 0 writes one.
    t.checkpoint_every_steps = 1_500;
    t.checkpoint_every_minutes = 0.0;
    let ckpt_dir = tempfile::tempdir().unwrap();
    let s = cylinder::make_specimen(&t).unwrap();
    let one = cylinder::run(&t, &s, &mut Quiet).unwrap();
    let want: Vec<Vec<u64>> = one.records.iter().map(record_bits).collect();
    assert!(one.summary.stop_reason.contains("below"));
    for ranks in [2, 3] {
        let (records, summary, end) = std::thread::scope(|sc| {
            let hs: Vec<_> = ThreadComm::group(ranks)
                .into_iter()
                .map(|c| {
                    let (t, s) = (&t, &s);
                    let dir = ckpt_dir.path().to_path_buf();
                    sc.spawn(move || {
                        let rank = c.rank();
                        let mut save = SaveOnce {
                            dir: (ranks == 2 && rank == 0).then_some(dir),
                        };
                        // Rank 0 builds the world; the others are handed their parts.
                        let s = (rank == 0).then_some(s);
                        let out = cylinder::run_split(t, s, c, DistOptions::default(), &mut save)
                            .unwrap();
                        (rank == 0).then_some((out.records, out.summary, out.end))
                    })
                })
                .collect();
            hs.into_iter()
                .filter_map(|h| h.join().unwrap())
                .next()
                .unwrap()
        });
        let got: Vec<Vec<u64>> = records.iter().map(record_bits).collect();
        println!(
            "{ranks} ranks: {} records, peak {:.3} MPa, {} broken",
            got.len(),
            summary.peak_stress_pa / 1e6,
            summary.broken_bonds_tension + summary.broken_bonds_shear
        );
        assert_eq!(got.len(), want.len(), "{ranks} ranks: number of records");
        let first = got.iter().zip(&want).position(|(a, b)| a != b);
        assert_eq!(first, None, "{ranks} ranks: first record that differs");
        assert_eq!(summary.stop_reason, one.summary.stop_reason);
        assert_eq!(
            summary.peak_stress_pa.to_bits(),
            one.summary.peak_stress_pa.to_bits()
        );
        assert_eq!(summary.broken_bonds_shear, one.summary.broken_bonds_shear);
        // Each contact's end counted once, by the owner of its first particle: the
        // ranks' counts add up to one world's.
        assert_eq!(
            summary.contact_steps, one.summary.contact_steps,
            "{ranks} ranks"
        );
        assert!(summary.contact_steps.ended > 0);
        // The end of the run, read without a gather: the failure log, the broken
        // bonds' ends and the mid-section the pictures draw, and the summary's counts
        // over the whole world, as one world's, bit for bit.
        assert_eq!(end.broken, one.end.broken, "{ranks} ranks: failure log");
        assert!(!end.broken.is_empty());
        let bits = |e: &dembond::lab::end_of_run::EndOfRun| {
            let ends: Vec<[u64; 6]> = e
                .broken_ends_m
                .iter()
                .map(|[a, b]| [a.x, a.y, a.z, b.x, b.y, b.z].map(f64::to_bits))
                .collect();
            (ends, e.mean_radius_m.to_bits(), e.section.clone())
        };
        assert_eq!(
            bits(&end),
            bits(&one.end),
            "{ranks} ranks: what the pictures draw"
        );
        assert!(!end.section.is_empty());
        assert_eq!(
            summary.bond_coordination_by_height.map(f64::to_bits),
            one.summary.bond_coordination_by_height.map(f64::to_bits),
            "{ranks} ranks: bond coordination by height"
        );
        assert_eq!(
            summary.broken_bonds_by_height,
            one.summary.broken_bonds_by_height
        );
        assert_eq!(
            (summary.particles, summary.bonds, summary.warnings.clone()),
            (
                one.summary.particles,
                one.summary.bonds,
                one.summary.warnings.clone()
            )
        );
        // The critical step: the lowest any part's re-estimates saw (the parts
        // rebuild at other steps than one world, on their own springs), within 1 % of
        // one world's here (0.02-0.06 % measured).
        println!(
            "critical step {:e} s ({}), one world {:e} s ({})",
            summary.critical_dt_s,
            summary.critical_limit,
            one.summary.critical_dt_s,
            one.summary.critical_limit
        );
        let rel = summary.critical_dt_s / one.summary.critical_dt_s - 1.0;
        assert!(
            rel.abs() < 0.01,
            "{ranks} ranks: critical step off by {rel:e}"
        );
    }
    // The 2-rank run's first checkpoint, written by each rank without a gather (two
    // part files and a manifest), goes on in one process with one world's records.
    let parts: Vec<_> = std::fs::read_dir(ckpt_dir.path().join("checkpoint.parts"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(parts.len(), 2, "one part file per rank: {parts:?}");
    let (w, saved) = ckpt::load(ckpt_dir.path()).unwrap();
    assert_eq!(saved.progress.step, 1_500);
    let resumed = cylinder::continue_run(w, saved.progress, &mut Quiet).unwrap();
    let got: Vec<Vec<u64>> = resumed.records.iter().map(record_bits).collect();
    assert_eq!(got.len(), want.len(), "resumed: number of records");
    let first = got.iter().zip(&want).position(|(a, b)| a != b);
    assert_eq!(
        first, None,
        "resumed on one process: first record that differs"
    );
}

/// Rank 0 of a split run asks for the first checkpoint that is due, in `dir`.
struct SaveOnce {
    dir: Option<std::path::PathBuf>,
}
impl dembond::lab::cylinder::Observer for SaveOnce {
    fn checkpoint(
        &mut self,
        p: &dembond::lab::cylinder::RunProgress,
    ) -> dembond::Result<Option<dembond::lab::runner::CheckpointFile>> {
        match self.dir.take() {
            Some(d) => dembond::lab::cylinder_checkpoint::file(&d, p, 0).map(Some),
            None => Ok(None),
        }
    }
}

/// The quick triaxial test at 5 MPa on 2 and 3 ranks: the confining stage (ramp and
/// servo, the membrane's cells merged over the ranks every step) takes the same steps,
/// and every record of the deviator curve to 0.6 % axial strain (70 % of the strain at
/// its peak, bonds breaking) is that of one world, bit for bit.
#[test]
fn quick_triaxial_on_two_and_three_ranks_records_what_one_world_does() {
    use dembond::lab::cylinder::{self, CylinderTest, Loading};
    let mut t = CylinderTest::preset("quick").unwrap();
    t.loading = Loading::Triaxial;
    t.confining_pa = 5e6;
    t.max_strain = 0.006;
    let s = cylinder::make_specimen(&t).unwrap();
    let one = cylinder::run(&t, &s, &mut Quiet).unwrap();
    let want: Vec<Vec<u64>> = one.records.iter().map(record_bits).collect();
    assert!(one.summary.consolidation_steps > 0);
    let broken = one.summary.broken_bonds_tension + one.summary.broken_bonds_shear;
    println!("one world: {} records, {broken} bonds broken", want.len());
    assert!(broken > 0, "the records reach the breaking of bonds");
    for ranks in [2, 3] {
        let (records, summary) = std::thread::scope(|sc| {
            let hs: Vec<_> = ThreadComm::group(ranks)
                .into_iter()
                .map(|c| {
                    let (t, s) = (&t, &s);
                    sc.spawn(move || {
                        let rank = c.rank();
                        let s = (rank == 0).then_some(s);
                        let out = cylinder::run_split(t, s, c, DistOptions::default(), &mut Quiet)
                            .unwrap();
                        (rank == 0).then_some((out.records, out.summary))
                    })
                })
                .collect();
            hs.into_iter()
                .filter_map(|h| h.join().unwrap())
                .next()
                .unwrap()
        });
        let got: Vec<Vec<u64>> = records.iter().map(record_bits).collect();
        println!(
            "{ranks} ranks: {} consolidation steps, {} records, q peak {:.3} MPa",
            summary.consolidation_steps,
            got.len(),
            summary.peak_stress_pa / 1e6
        );
        assert_eq!(
            summary.consolidation_steps, one.summary.consolidation_steps,
            "{ranks} ranks: steps to settle"
        );
        assert_eq!(got.len(), want.len(), "{ranks} ranks: number of records");
        let first = got.iter().zip(&want).position(|(a, b)| a != b);
        assert_eq!(first, None, "{ranks} ranks: first record that differs");
        assert_eq!(
            summary.peak_stress_pa.to_bits(),
            one.summary.peak_stress_pa.to_bits()
        );
    }
}

/// The files a scene run wrote, by name (the manifest and summary left out: they hold
/// the folder's path and the run's wall time), and its report as JSON without the
/// diagnostics each rank has its own of.
fn scene_outputs(dir: &std::path::Path, report: &dembond::scene::SceneReport) -> Outputs {
    let mut files = std::collections::BTreeMap::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let name = p.strip_prefix(dir).unwrap().display().to_string();
            if p.is_dir() {
                todo.push(p);
            } else if !["manifest.json", "summary.json"].contains(&name.as_str()) {
                files.insert(name, std::fs::read(&p).unwrap());
            }
        }
    }
    let mut json = serde_json::to_value(report).unwrap();
    let m = json.as_object_mut().unwrap();
    for k in [
        "wall_s",
        "stage_wall_s",
        "counters",
        "pair_list_updates",
        "critical_dt_s",
        "critical_limit",
        "warnings",
        "files",
        "ranks",
    ] {
        m.remove(k);
    }
    Outputs { files, json }
}

struct Outputs {
    files: std::collections::BTreeMap<String, Vec<u8>>,
    json: serde_json::Value,
}

/// The frames a split run wrote in pieces (`X.pvtp` naming `ranks` `.vtp` pieces),
/// each checked against one world's `X.vtp` ([`vtk::assert_pieces_are_the_whole`]) and
/// then replaced in `got` by that file, and the collections' references to them by
/// its name, so that the rest compares byte for byte. Returns how many there were.
fn frames_from_pieces(
    got: &mut std::collections::BTreeMap<String, Vec<u8>>,
    want: &std::collections::BTreeMap<String, Vec<u8>>,
    ranks: usize,
) -> usize {
    let text = |b: &[u8]| String::from_utf8(b.to_vec()).unwrap();
    let indexes: Vec<String> = got
        .keys()
        .filter(|k| k.ends_with(".pvtp"))
        .cloned()
        .collect();
    for name in &indexes {
        let sources = vtk::pvtp_sources(&text(&got[name]));
        assert_eq!(sources.len(), ranks, "{name}: one piece per rank");
        let pieces: Vec<vtk::Vtp> = sources
            .iter()
            .map(|s| vtk::read_vtp(&text(&got.remove(&format!("vtk/{s}")).unwrap())))
            .collect();
        let one = name.replace(".pvtp", ".vtp");
        let whole = vtk::read_vtp(&text(&want[&one]));
        let (lines, points) = vtk::assert_pieces_are_the_whole(&whole, &pieces, name);
        assert!(lines + points > 0, "{name}: empty");
        got.remove(name);
        got.insert(one.clone(), want[&one].clone());
    }
    for pvd in ["particles.pvd", "bonds.pvd"] {
        if let Some(b) = got.get_mut(pvd) {
            *b = text(b).replace(".pvtp\"", ".vtp\"").into_bytes();
        }
    }
    indexes.len()
}

/// `scene` run on one world, then split over `ranks` thread ranks: the same files,
/// byte for byte, and the same report (stop reason, steps, energies, bonds, plates,
/// centre of mass).
fn scene_split_matches(scene: &dembond::scene::Scene, ranks: &[usize]) -> Outputs {
    use dembond::scene::{RunHooks, build_world, run_world, run_world_split};
    let base = std::path::Path::new("assets");
    let dir = tempfile::tempdir().unwrap();
    let one_dir = dir.path().join("one");
    let one = run_world(scene, build_world(scene, base).unwrap(), Some(&one_dir)).unwrap();
    assert!(one.report.ranks.is_empty(), "one world: no load rows");
    let want = scene_outputs(&one_dir, &one.report);
    for &n in ranks {
        let out = dir.path().join(format!("split{n}"));
        let report = std::thread::scope(|sc| {
            let hs: Vec<_> = ThreadComm::group(n)
                .into_iter()
                .map(|c| {
                    let out = (c.rank() == 0).then(|| out.clone());
                    sc.spawn(move || {
                        let rank = c.rank();
                        // Only rank 0 builds the world.
                        let w = (rank == 0).then(|| build_world(scene, base).unwrap());
                        let opts = DistOptions::default();
                        let run =
                            run_world_split(scene, w, c, opts, out.as_deref(), RunHooks::default())
                                .unwrap();
                        (rank, run.report)
                    })
                })
                .collect();
            let reports: Vec<_> = hs.into_iter().map(|h| h.join().unwrap()).collect();
            // Every rank reports the same pair-list updates: the sum over the ranks
            // (each rebuilds its own lists), at least one full rebuild each.
            let updates = reports[0].1.pair_list_updates;
            assert!(updates.full >= n as u64, "{n} ranks: {updates:?}");
            for (rank, r) in &reports {
                assert_eq!(r.pair_list_updates, updates, "{n} ranks: rank {rank}'s");
            }
            reports.into_iter().find(|(rank, _)| *rank == 0).unwrap().1
        });
        // Rank 0's report has each rank's load: every particle owned once, each
        // rank's updates adding up to the total.
        assert_eq!(report.ranks.len(), n, "{n} ranks: load rows");
        let owned: usize = report.ranks.iter().map(|r| r.owned).sum();
        assert_eq!(owned, one.report.particles, "{n} ranks: owned particles");
        let full: u64 = report.ranks.iter().map(|r| r.pair_list_updates.full).sum();
        assert_eq!(full, report.pair_list_updates.full, "{n} ranks: rebuilds");
        // Not asserted: that every rank owns some. The rebalance cuts by the ranks'
        // measured speeds, which depend on the machine (one run here left a rank of
        // three an empty slab).
        for (k, r) in report.ranks.iter().enumerate() {
            assert_eq!(r.rank, k);
        }
        let mut got = scene_outputs(&out, &report);
        let pieced = frames_from_pieces(&mut got.files, &want.files, n);
        assert!(pieced > 0, "{n} ranks: no frame written in pieces");
        assert_eq!(
            got.files.keys().collect::<Vec<_>>(),
            want.files.keys().collect::<Vec<_>>(),
            "{n} ranks: files written"
        );
        for (name, bytes) in &want.files {
            assert!(&got.files[name] == bytes, "{n} ranks: {name} differs");
        }
        assert_eq!(got.json, want.json, "{n} ranks: report");
    }
    want
}

#[test]
fn a_bonded_beam_scene_split_over_two_and_three_ranks_writes_what_one_world_does() {
    // Stops at its 20th broken bond: a count over every rank, every step.
    let scene = dembond::scene::load_scene(std::path::Path::new("assets/bonded_beam.ron")).unwrap();
    // Chosen pairs, bonded ones among them, one named high particle first: read from
    // the rank owning the pair's lower particle, signed as named.
    let scene = dembond::scene::apply_overrides(
        scene,
        &[(
            "outputs.pairs".into(),
            "[[0, 1], [3, 2], [10, 11], [40, 0]]".into(),
        )],
    )
    .unwrap();
    let one = scene_split_matches(&scene, &[2, 3]);
    let pairs = String::from_utf8(one.files["pairs.csv"].clone()).unwrap();
    assert!(
        pairs
            .lines()
            .skip(1)
            .any(|l| l.split(',').nth(8) == Some("1")),
        "some chosen pair must be bonded: {pairs:.400}"
    );
    let r = &one.json;
    println!("one world: {} steps, stop {}", r["steps"], r["stop_reason"]);
    assert_eq!(r["stop_reason"], "bonds_broken_at_least: 20");
    let broken =
        r["bonds_broken_tension"].as_u64().unwrap() + r["bonds_broken_shear"].as_u64().unwrap();
    assert!(broken >= 20, "{broken} bonds broken");
}

#[test]
fn a_granular_drop_split_over_three_ranks_stops_at_the_step_one_world_does() {
    // Stops when its kinetic energy falls below 5 µJ (about 95,000 steps after the
    // impact): every rank's exact sum, merged, every step.
    let scene =
        dembond::scene::load_scene(std::path::Path::new("assets/granular_drop.ron")).unwrap();
    let every = format!(
        "[{}]",
        (0..108)
            .map(|k| k.to_string())
            .collect::<Vec<_>>()
            .join(",")
    );
    let scene = dembond::scene::apply_overrides(
        scene,
        &[
            ("stop.kinetic_energy_below_j".into(), "5e-6".into()),
            ("stop.min_steps".into(), "80000".into()),
            ("outputs.vtk_every_steps".into(), "40000".into()),
            // Every particle's row: a record at a redistribution's step holds the
            // force each particle's owner summed, not a ghost's part of it.
            ("outputs.particles".into(), every),
            // Pairs that touch once settled, named either way round.
            (
                "outputs.pairs".into(),
                "[[0, 1], [1, 0], [0, 6], [107, 100]]".into(),
            ),
        ],
    )
    .unwrap();
    let one = scene_split_matches(&scene, &[3]);
    let r = &one.json;
    println!("one world: {} steps, stop {}", r["steps"], r["stop_reason"]);
    let steps = r["steps"].as_u64().unwrap();
    assert!(
        r["stop_reason"]
            .as_str()
            .unwrap()
            .starts_with("kinetic_energy_below_j"),
        "{}",
        r["stop_reason"]
    );
    assert!(steps > 80_000 && steps < 200_000, "{steps} steps");
}

/// A frame drawn by the ranks without a gather: the pieces of the breaking block on 2
/// and 3 ranks, put together by whole-world number, are the gathered world's frame —
/// every particle once with its position and broken-bond count, every intact bond and
/// every broken one (with its mode) once, every line's ends at their particles' bits.
#[test]
fn frame_pieces_put_together_are_the_whole_worlds_frame() {
    use dembond::dist::FramePiece;
    use std::collections::BTreeMap;
    for ranks in [2, 3] {
        let (pieces, whole) = std::thread::scope(|s| {
            let hs: Vec<_> = ThreadComm::group(ranks)
                .into_iter()
                .map(|c| {
                    s.spawn(move || {
                        let mut d = DistWorld::new(block(), c, split_options()).unwrap();
                        d.run(STEPS).unwrap();
                        let piece = d.frame_piece().unwrap();
                        let positions: Vec<[u64; 3]> = piece
                            .point_positions(d.local())
                            .iter()
                            .map(|x| x.map(f64::to_bits))
                            .collect();
                        let g = d.gather().unwrap();
                        ((piece, positions), g)
                    })
                })
                .collect();
            let mut pieces = Vec::new();
            let mut whole = None;
            for h in hs {
                let (p, g) = h.join().unwrap();
                pieces.push(p);
                whole = whole.or(g);
            }
            (pieces, whole.unwrap())
        });
        let want = FramePiece::whole(&whole);
        let x = |g: u32| whole.state().position[g as usize].map(f64::to_bits);
        let mut particles = BTreeMap::new();
        let mut bonds = BTreeMap::new();
        let mut broken = Vec::new();
        let mut far_ends = 0;
        for (piece, positions) in &pieces {
            assert_eq!(positions.len(), piece.points());
            assert_eq!(piece.end_points.len(), piece.end_ids.len());
            let id_of = |p: u32| {
                let p = p as usize;
                if p < piece.ids.len() {
                    piece.ids[p]
                } else {
                    piece.end_ids[p - piece.ids.len()]
                }
            };
            for (p, pos) in positions.iter().enumerate() {
                let g = id_of(p as u32);
                assert_eq!(*pos, [x(g)[0], x(g)[1], x(g)[2]], "particle {g}'s point");
            }
            for (k, &g) in piece.ids.iter().enumerate() {
                let before = particles.insert(g, piece.broken_at[k]);
                assert!(before.is_none(), "particle {g} drawn twice");
            }
            far_ends += piece.end_ids.len();
            for &(_, [a, b]) in &piece.bonds {
                let pair = [id_of(a), id_of(b)];
                assert!(
                    bonds.insert(pair, ()).is_none(),
                    "bond {pair:?} drawn twice"
                );
            }
            for &(mode, [a, b]) in &piece.broken {
                broken.push((format!("{mode:?}"), [id_of(a), id_of(b)]));
            }
        }
        let want_particles: BTreeMap<u32, i32> = want
            .ids
            .iter()
            .copied()
            .zip(want.broken_at.iter().copied())
            .collect();
        assert!(
            particles == want_particles,
            "{ranks} ranks: particles and broken counts ({} drawn of {})",
            particles.len(),
            want_particles.len()
        );
        let want_bonds: BTreeMap<[u32; 2], ()> = want.bonds.iter().map(|&(_, p)| (p, ())).collect();
        assert!(
            bonds == want_bonds,
            "{ranks} ranks: intact bonds ({} drawn of {})",
            bonds.len(),
            want_bonds.len()
        );
        let mut want_broken: Vec<_> = want
            .broken
            .iter()
            .map(|&(m, p)| (format!("{m:?}"), p))
            .collect();
        broken.sort();
        want_broken.sort();
        assert!(!want_broken.is_empty(), "the block breaks bonds");
        assert_eq!(broken, want_broken, "{ranks} ranks: broken bonds");
        println!(
            "{ranks} ranks: {} particles, {} bonds, {} broken, {far_ends} ends drawn by a rank not owning them",
            particles.len(),
            bonds.len(),
            broken.len()
        );
        assert!(far_ends > 0, "some bonds cross a rank boundary");
    }
}

/// The BVH and grid pair sources list the pairs rapier's broad phase lists, so a run
/// writes the same files with any: the granular drop (contacts with the floor, the
/// walls and each other forming and ending; with the grid also on 2 ranks, whose
/// parts, made again at each redistribution, keep the source) and the bonded beam
/// (bonds breaking). A world switched to another source in the middle of its run goes
/// on as before.
#[test]
fn the_bvh_and_grid_pair_sources_write_what_rapiers_does() {
    use dembond::engine::pairs::PairSourceKind;
    use dembond::scene::{apply_overrides, build_world, load_scene};
    let base = std::path::Path::new("assets");
    let drop = apply_overrides(
        load_scene(std::path::Path::new("assets/granular_drop.ron")).unwrap(),
        &[
            // Settled on the floor (as in the three-rank test above).
            ("stop.kinetic_energy_below_j".into(), "5e-6".into()),
            ("stop.min_steps".into(), "80000".into()),
            ("outputs.vtk_every_steps".into(), "40000".into()),
            (
                "outputs.pairs".into(),
                "[[0, 1], [0, 6], [107, 100]]".into(),
            ),
        ],
    )
    .unwrap();
    let beam = load_scene(std::path::Path::new("assets/bonded_beam.ron")).unwrap();
    let mut steps = 0;
    for (name, scene) in [("drop", drop.clone()), ("beam", beam)] {
        let rapier = scene_split_matches(&scene, &[]);
        for (kind, ranks) in [(PairSourceKind::Bvh, &[][..]), (PairSourceKind::Grid, &[2])] {
            let ranks = if name == "drop" { ranks } else { &[] };
            let other = apply_overrides(
                scene.clone(),
                &[("pair_source".into(), format!("{kind:?}"))],
            )
            .unwrap();
            assert_eq!(build_world(&other, base).unwrap().pair_source(), kind);
            let with = scene_split_matches(&other, ranks);
            for (file, bytes) in &rapier.files {
                assert!(
                    &with.files[file] == bytes,
                    "{name}, {kind:?}: {file} differs"
                );
            }
            // The same report but for the source it names (one world's and rank 0's
            // part's: the split compared them).
            assert_eq!(rapier.json["pair_source"], "Rapier");
            assert_eq!(with.json["pair_source"], format!("{kind:?}"), "{name}");
            let mut json = with.json.clone();
            json["pair_source"] = "Rapier".into();
            assert_eq!(json, rapier.json, "{name}, {kind:?}: report");
        }
        println!(
            "{name}: {} steps, {} touching, {} on plates, {} bonds broken",
            rapier.json["steps"],
            rapier.json["touching_contacts"],
            rapier.json["touching_plate_contacts"],
            rapier.json["bonds_broken_shear"].as_u64().unwrap()
                + rapier.json["bonds_broken_tension"].as_u64().unwrap()
        );
        if name == "drop" {
            // It landed and bounced: contacts formed and ended.
            let ended = rapier.json["contact_steps"]["ended"].as_u64().unwrap();
            assert!(ended > 10, "{ended} contacts ended");
            steps = rapier.json["steps"].as_u64().unwrap();
        }
    }
    // The drop's first third on rapier's source, the second on the BVH, the last (the
    // impact) on the grid: the same bits as on rapier's throughout.
    let mut a = build_world(&drop, base).unwrap();
    let mut b = build_world(&drop, base).unwrap();
    for k in 0..steps {
        if k == steps / 3 {
            b.use_pair_source(PairSourceKind::Bvh);
            assert_eq!(b.pair_source(), PairSourceKind::Bvh);
        }
        if k == 2 * steps / 3 {
            b.use_pair_source(PairSourceKind::Grid);
            assert_eq!(b.pair_source(), PairSourceKind::Grid);
        }
        a.step().unwrap();
        b.step().unwrap();
    }
    assert_eq!(bits(&a), bits(&b));
}
