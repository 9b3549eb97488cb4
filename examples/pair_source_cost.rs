//! What one pair-list update costs with each pair source, on the granular drop's
//! lattice (benches/granular): `python3 benches/granular/lattice.py DIR`, then
//! `cargo run --release --example pair_source_cost -- DIR/lattice.csv [SKIN_MM] [UPDATES]`
//! (threads: `RAYON_NUM_THREADS`).
//!
//! Each update first moves every sphere by a random step of up to a quarter of the
//! skin in each direction (a Verlet list's particles move less than half the skin
//! between updates), then lists the pairs with each source; the lists are checked
//! equal. Prints the mean time per update (ms) and the pairs listed. With a scene file
//! as the fourth argument (benches/granular/drop.ron beside the lattice), it then times
//! the world's whole list update (`World::rebuild_pairs`: the source, then the contact
//! stores' history carried over and their gather lists) with each source.
use dembond::engine::contact::PlateView;
use dembond::engine::pairs::{BvhPairSource, GridPairSource, PairSource, RapierPairSource};
use dembond::engine::state::Vec3;
use dembond::pack::lattice::SplitMix64;
use std::time::{Duration, Instant};

fn main() {
    let mut args = std::env::args().skip(1);
    let path = args.next().expect("a lattice.csv");
    let skin_m = args.next().map_or(0.4, |s| s.parse().expect("SKIN_MM")) * 1e-3;
    let updates: u32 = args.next().map_or(20, |s| s.parse().expect("UPDATES"));
    let text = std::fs::read_to_string(&path).expect("readable lattice");
    let (mut x, mut r) = (Vec::new(), Vec::new());
    for line in text.lines().skip(1) {
        let v: Vec<f64> = line
            .split(',')
            .map(|f| f.parse().expect("a number"))
            .collect();
        x.push(Vec3::new(v[0], v[1], v[2]));
        r.push(v[3]);
    }
    let floor = PlateView {
        center: Vec3::new(0.0275, 0.0275, -0.005),
        half_extents: Vec3::new(0.04, 0.04, 0.005),
        velocity: Vec3::zeros(),
        material: 0,
        jaw: None,
    };
    let plates = vec![floor];
    let pool = rayon::ThreadPoolBuilder::new().build().expect("a pool");
    pool.install(|| {
        let mut rapier = RapierPairSource::new(&x, &r, &plates);
        let mut bvh = BvhPairSource::new(Vec::new());
        let mut grid = GridPairSource::new(Vec::new());
        let mut rng = SplitMix64(7);
        let (mut t_rapier, mut t_bvh, mut t_fresh) = (Duration::ZERO, Duration::ZERO, Duration::ZERO);
        let mut pairs = 0;
        for _ in 0..updates {
            for p in x.iter_mut() {
                for c in p.iter_mut() {
                    *c += rng.symmetric() * 0.25 * skin_m;
                }
            }
            let t = Instant::now();
            let a = rapier.candidates(&x, &r, &plates, skin_m);
            t_rapier += t.elapsed();
            let t = Instant::now();
            let b = bvh.candidates(&x, &r, &plates, skin_m);
            t_bvh += t.elapsed();
            let t = Instant::now();
            let c = grid.candidates(&x, &r, &plates, skin_m);
            t_fresh += t.elapsed();
            assert_eq!(a, b);
            assert_eq!(b, c);
            pairs = a.spheres.len();
        }
        let ms = |t: Duration| t.as_secs_f64() * 1e3 / f64::from(updates);
        println!(
            "{} spheres, skin {} mm, {} threads, {pairs} sphere pairs: ms per update: rapier {:.2}, bvh (kept, refitted) {:.2}, grid {:.2}",
            x.len(),
            skin_m * 1e3,
            rayon::current_num_threads(),
            ms(t_rapier),
            ms(t_bvh),
            ms(t_fresh)
        );
    });
    let Some(scene) = args.next() else { return };
    for kind in ["Rapier", "Bvh", "Grid"] {
        use dembond::scene::{apply_overrides, build_world, load_scene};
        let path = std::path::Path::new(&scene);
        let s = apply_overrides(
            load_scene(path).expect("a scene"),
            &[
                ("pair_source".into(), kind.into()),
                ("skin_m".into(), format!("{skin_m}")),
            ],
        )
        .expect("overrides");
        let mut w = build_world(&s, path.parent().expect("a folder")).expect("a world");
        pool.install(|| {
            w.run(10).expect("steps");
            w.reset_timers();
            for _ in 0..updates {
                w.rebuild_pairs();
            }
            let s = w.timers().seconds();
            println!(
                "{kind}: World::rebuild_pairs {:.2} ms per update, of which the critical step's check {:.2} ({} candidate pairs)",
                (s.pairs + s.critical_step) * 1e3 / f64::from(updates),
                s.critical_step * 1e3 / f64::from(updates),
                w.contacts().pairs.len()
            );
        });
    }
}
