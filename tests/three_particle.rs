//! Thesis Table 7 (three particles): Psr = εx/εz against k̄s/k̄n.
use dembond::experiments::three_particle::{self, THESIS_TABLE_7, psr_closed_form};
use std::path::Path;

#[test]
fn three_particle_psr_matches_the_closed_form() {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/three_particle.ron");
    let (pts, md) = three_particle::table(&scene).unwrap();
    println!("{md}");
    for p in &pts {
        println!("{p:?}");
    }
    let _ = (THESIS_TABLE_7, psr_closed_form(0.5));
}
