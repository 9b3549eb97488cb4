//! Scene groups: named sets of particles, selected by index range or list, by a box
//! or a cylinder their centres lie in at the start, or by a tag their source carries;
//! `all` is always defined. Loads, fixtures (and outputs) name them. Not here: what is
//! done with a group ([`super::build`]).

use super::schema::{GroupDef, Selection};
use crate::engine::world::ParticleSpec;
use crate::error::Problem;
use std::collections::HashMap;

/// The members (particle indices, ascending) of every group, `all` included; a
/// problem for each group that is malformed, named twice, or selects nothing.
pub fn resolve(
    defs: &[GroupDef],
    specs: &[ParticleSpec],
    tags: &[Option<String>],
    e: &mut Vec<Problem>,
) -> HashMap<String, Vec<usize>> {
    let n = specs.len();
    let mut out = HashMap::new();
    out.insert("all".to_string(), (0..n).collect::<Vec<_>>());
    for (k, g) in defs.iter().enumerate() {
        let path = format!("groups[{k}]");
        if out.contains_key(&g.name) {
            e.push(Problem::new(
                format!("{path}.name"),
                format!("\"{}\"", g.name),
                "a group of this name exists already",
            ));
            continue;
        }
        let sel = format!("{path}.select");
        let inside = |f: &dyn Fn(&ParticleSpec) -> bool| -> Vec<usize> {
            (0..n).filter(|&i| f(&specs[i])).collect()
        };
        let members: Vec<usize> = match &g.select {
            Selection::Range { from, to } => {
                if from >= to || *to > n {
                    e.push(Problem::new(
                        format!("{sel}.Range"),
                        format!("{from}..{to}"),
                        &format!("needs from < to ≤ {n} (the particle count)"),
                    ));
                    continue;
                }
                (*from..*to).collect()
            }
            Selection::Indices(list) => {
                if let Some(bad) = list.iter().find(|&&i| i >= n) {
                    e.push(Problem::new(
                        format!("{sel}.Indices"),
                        bad,
                        &format!("no such particle ({n} defined)"),
                    ));
                    continue;
                }
                let mut v = list.clone();
                v.sort_unstable();
                v.dedup();
                v
            }
            Selection::Box { min_m, max_m } => {
                if !(0..3)
                    .all(|c| min_m[c].is_finite() && max_m[c].is_finite() && min_m[c] < max_m[c])
                {
                    e.push(Problem::new(
                        format!("{sel}.Box"),
                        format!("{min_m:?}..{max_m:?}"),
                        "needs finite corners with min < max on every axis",
                    ));
                    continue;
                }
                inside(&|s| (0..3).all(|c| s.position[c] >= min_m[c] && s.position[c] <= max_m[c]))
            }
            Selection::Cylinder {
                center_m,
                axis,
                radius_m,
                half_length_m,
            } => {
                let sound = *axis <= 2
                    && radius_m.is_finite()
                    && *radius_m > 0.0
                    && half_length_m.is_finite()
                    && *half_length_m > 0.0
                    && center_m.iter().all(|c| c.is_finite());
                if !sound {
                    e.push(Problem::new(
                        format!("{sel}.Cylinder"),
                        format!("axis {axis}, radius {radius_m}, half length {half_length_m}"),
                        "needs axis 0, 1 or 2, a finite centre and radius and half length > 0",
                    ));
                    continue;
                }
                let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
                inside(&|s| {
                    let d = s.position - crate::engine::state::Vec3::from(*center_m);
                    d[*axis].abs() <= *half_length_m
                        && d[a] * d[a] + d[b] * d[b] <= radius_m * radius_m
                })
            }
            Selection::Tag(tag) => (0..n)
                .filter(|&i| tags[i].as_deref() == Some(tag))
                .collect(),
        };
        if members.is_empty() {
            e.push(Problem::new(
                sel,
                format!("{:?}", g.select),
                "selects no particle",
            ));
            continue;
        }
        out.insert(g.name.clone(), members);
    }
    out
}
