//! Property test of the scene loader: random and mutated scene files never panic; they
//! load, or they give a clean error.

use dembond::scene::{self, parse_scene};
use proptest::prelude::*;
use std::path::Path;

const GOOD: &str = r#"Scene(
    name: "pair",
    materials: [
        (name: "concrete", density_kg_m3: 2400, young_modulus_pa: 17e9, poisson_ratio: 0.15),
        (name: "steel", density_kg_m3: 7830, young_modulus_pa: 200e9, poisson_ratio: 0.3),
    ],
    particles: [
        Explicit([
            (position_m: (0, 0, 1e-3), radius_m: 1e-3, material: "concrete"),
            (position_m: (2e-3, 0, 1e-3), radius_m: 1e-3, material: "concrete", velocity_m_s: (0.1, 0, 0)),
        ]),
    ],
    plates: [
        (name: "floor", center_m: (0, 0, -1e-3), half_extents_m: (5e-3, 5e-3, 1e-3), material: "steel"),
    ],
    contact: HertzMindlin(restitution: 0.5, friction: 0.4),
    bond: (modulus_pa: 150e9, tensile_strength_pa: 1e8),
    effects: (gravity: (0, 0, -9.81), rolling_resistance: true),
    time_step: Auto(safety: 0.5),
    stop: (steps: 5),
)"#;

/// Loads and builds (never runs more than a few steps): any outcome but a panic.
fn exercise(text: &str) {
    if let Ok(sc) = parse_scene(text, "fuzz.ron")
        && let Ok(w) = scene::build_world(&sc, Path::new("."))
    {
        let _ = scene::run_world(&sc, w, None);
    }
}

#[derive(Debug, Clone)]
enum Edit {
    Delete(usize, usize),
    Insert(usize, String),
    Replace(usize, char),
    Number(usize, f64),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (0..GOOD.len(), 1usize..20).prop_map(|(a, n)| Edit::Delete(a, n)),
        (0..GOOD.len(), "[(),:\\[\\]a-z0-9.e\" -]{1,12}").prop_map(|(a, s)| Edit::Insert(a, s)),
        (0..GOOD.len(), any::<char>()).prop_map(|(a, c)| Edit::Replace(a, c)),
        (
            0..GOOD.len(),
            prop_oneof![
                Just(f64::NAN),
                Just(-1.0),
                Just(0.0),
                Just(1e300),
                Just(0.5),
                any::<f64>()
            ]
        )
            .prop_map(|(a, v)| Edit::Number(a, v)),
    ]
}

fn apply(text: &str, e: &Edit) -> String {
    let chars: Vec<char> = text.chars().collect();
    let clamp = |i: usize| i.min(chars.len());
    let s: String = match e {
        Edit::Delete(a, n) => chars[..clamp(*a)]
            .iter()
            .chain(&chars[clamp(a + n)..])
            .collect(),
        Edit::Insert(a, ins) => {
            let mut v: String = chars[..clamp(*a)].iter().collect();
            v.push_str(ins);
            v.extend(&chars[clamp(*a)..]);
            v
        }
        Edit::Replace(a, c) => {
            let mut v = chars.clone();
            if *a < v.len() {
                v[*a] = *c;
            }
            v.into_iter().collect()
        }
        Edit::Number(a, x) => {
            // Replace the number that starts at or after `a` with x.
            let start = (clamp(*a)..chars.len()).find(|&k| chars[k].is_ascii_digit());
            match start {
                Some(k) => {
                    let end = (k..chars.len())
                        .find(|&j| {
                            !(chars[j].is_ascii_alphanumeric()
                                || chars[j] == '.'
                                || chars[j] == '-')
                        })
                        .unwrap_or(chars.len());
                    let mut v: String = chars[..k].iter().collect();
                    v.push_str(&format!("{x:?}"));
                    v.extend(&chars[end..]);
                    v
                }
                None => text.to_string(),
            }
        }
    };
    s
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, .. ProptestConfig::default() })]

    #[test]
    fn mutated_scenes_never_panic(edits in prop::collection::vec(edit(), 1..4)) {
        let mut text = GOOD.to_string();
        for e in &edits {
            text = apply(&text, e);
        }
        exercise(&text);
    }

    #[test]
    fn random_text_never_panics(text in "\\PC{0,200}") {
        exercise(&text);
    }
}

#[test]
fn the_unmutated_scene_loads() {
    let sc = parse_scene(GOOD, "good.ron").unwrap();
    scene::build_world(&sc, Path::new(".")).unwrap();
}
