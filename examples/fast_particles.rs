//! Which particles move fastest in a cylinder run's checkpoint, and how many bonds
//! they have: `cargo run --release --example fast_particles -- DIR`.
use dembond::lab::cylinder_checkpoint::load;
fn main() {
    let dir = std::env::args().nth(1).expect("a run folder");
    let (w, _) = load(std::path::Path::new(&dir)).unwrap();
    let s = w.state();
    let coord = w.bonds().coordination();
    let mut v: Vec<(f64, usize)> = s
        .velocity
        .iter()
        .enumerate()
        .map(|(k, v)| (v.norm(), k))
        .collect();
    v.sort_by(|a, b| b.0.total_cmp(&a.0));
    println!("dt {:e} s, skin {:e}", w.dt(), 0.1 * w.model().radius[0]);
    for &(sp, k) in v.iter().take(12) {
        let d = (s.position[k] - s.initial_position[k]).norm();
        println!(
            "particle {k}: |v| {sp:.3e} m/s, bonds {}, moved {d:.3e} m, at {:?}",
            coord[k],
            s.position[k].as_slice()
        );
    }
    let zero = coord.iter().filter(|&&c| c == 0).count();
    println!(
        "{} particles without a bond; {} above 0.1 m/s",
        zero,
        v.iter().filter(|x| x.0 > 0.1).count()
    );
}
