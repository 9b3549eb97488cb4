//! From text to a [`World`]: parsing with positions, overrides, every check, building.
//!
//! Order: [`parse_scene`] (syntax, unknown fields, wrong types: the first such error,
//! with file, line and column; serde cannot go on past it) → [`apply_overrides`] →
//! [`build_world`], which collects *every* value problem of the scene (each with the
//! field's path and value), adds those only a built world can find (initial overlaps,
//! a fixed time step above the critical one), and builds nothing unless the list is
//! empty.

use super::groups;
use super::packing;
use super::schema::*;
use crate::engine::model::Material;
use crate::engine::plates::{Plate, PlateMotion};
use crate::engine::state::Vec3;
use crate::engine::world::{ParticleSpec, TimeStep, World, WorldBuilder};
use crate::error::{DembondError, Problem, Result};
use ron::extensions::Extensions;
use std::collections::HashMap;
use std::path::Path;

/// RON extensions every scene gets without declaring them: `implicit_some` (write `1e-7`
/// for `Some(1e-7)`) and `unwrap_variant_newtypes` (write `HertzMindlin(friction: 0.3)`
/// for `HertzMindlin((friction: 0.3))`).
pub fn ron_options() -> ron::Options {
    ron::Options::default()
        .with_default_extension(Extensions::IMPLICIT_SOME | Extensions::UNWRAP_VARIANT_NEWTYPES)
}

/// Parses scene text; `origin` (usually the file path) labels errors.
pub fn parse_scene(text: &str, origin: &str) -> Result<Scene> {
    ron_options()
        .from_str::<Scene>(text)
        .map_err(|e| DembondError::Parse {
            file: origin.to_string(),
            line: e.span.start.line,
            column: e.span.start.col,
            message: e.code.to_string(),
        })
}

/// Reads and parses a scene file.
pub fn load_scene(path: &Path) -> Result<Scene> {
    let text = std::fs::read_to_string(path).map_err(|e| DembondError::Io {
        context: format!("reading scene {}", path.display()),
        source: e,
    })?;
    parse_scene(&text, &path.display().to_string())
}

/// Sets fields by path, e.g. `("stop.steps", "100")`,
/// `("bond.stiffness_ratio", "0.6")`, `("particles[0].Explicit[1].radius_m", "2e-3")`.
/// The value is read as JSON where it parses as JSON (numbers, `true`, `null`,
/// `[1, 2]`), else as a string. Enum variants are path segments as in problem paths
/// (`contact.HertzMindlin.friction`). The result is checked against the schema again.
pub fn apply_overrides(scene: Scene, overrides: &[(String, String)]) -> Result<Scene> {
    if overrides.is_empty() {
        return Ok(scene);
    }
    let mut v = serde_json::to_value(&scene)
        .map_err(|e| DembondError::Other(format!("overrides: cannot represent scene: {e}")))?;
    for (path, value) in overrides {
        let new: serde_json::Value = serde_json::from_str(value)
            .unwrap_or_else(|_| serde_json::Value::String(value.clone()));
        let slot = lookup(&mut v, path).ok_or_else(|| {
            DembondError::Invalid(vec![Problem::new(
                path.clone(),
                value,
                "override: no such field in this scene",
            )])
        })?;
        *slot = new;
    }
    serde_json::from_value(v).map_err(|e| {
        DembondError::Invalid(vec![Problem::new(
            "overrides",
            format!("{overrides:?}"),
            &format!("the overridden scene does not fit the schema: {e}"),
        )])
    })
}

fn lookup<'a>(v: &'a mut serde_json::Value, path: &str) -> Option<&'a mut serde_json::Value> {
    let mut cur = v;
    for seg in path.replace('[', ".").replace(']', "").split('.') {
        if seg.is_empty() {
            continue;
        }
        cur = match cur {
            serde_json::Value::Object(m) => {
                if !m.contains_key(seg) {
                    // Option fields that are None serialise as null and are present;
                    // anything else missing is a wrong path.
                    return None;
                }
                m.get_mut(seg)?
            }
            serde_json::Value::Array(a) => a.get_mut(seg.parse::<usize>().ok()?)?,
            // A unit variant written as a string ("Fixed") cannot hold fields.
            _ => return None,
        };
    }
    Some(cur)
}

/// The World a scene describes, with every problem listed if there are any.
/// `base_dir` is where relative paths (packing files) are taken from.
pub fn build_world(scene: &Scene, base_dir: &Path) -> Result<World> {
    build_world_and_outputs(scene, base_dir).map(|(w, _)| w)
}

/// [`build_world`], and the particles `particles.csv` records: `outputs.particles` and
/// every member of the groups in `outputs.groups` (`"all"` for every particle),
/// ascending, once each, from the same build. A run needs the groups resolved
/// ([`super::run_world_with`] refuses unresolved ones): set `outputs.particles` to
/// these and clear `outputs.groups`, as `dembond run` does.
pub fn build_world_and_outputs(scene: &Scene, base_dir: &Path) -> Result<(World, Vec<usize>)> {
    let (b, paths, problems, groups) = build_parts(scene, base_dir);
    let mut outputs = scene.outputs.particles.clone();
    for name in &scene.outputs.groups {
        outputs.extend(groups.get(name).into_iter().flatten());
    }
    outputs.sort_unstable();
    outputs.dedup();
    let w = build_from(scene, b, paths, problems)?;
    Ok((w, outputs))
}

fn build_from(
    scene: &Scene,
    b: Option<WorldBuilder>,
    paths: ParticlePaths,
    mut problems: Vec<Problem>,
) -> Result<World> {
    // The builder re-checks what we checked (under its own field names); run it when
    // the values it checks are sound, for the problems only a built world finds.
    let Some(b) = b else {
        return Err(DembondError::Invalid(problems));
    };
    match b.build() {
        Ok(mut w) if problems.is_empty() => {
            if let TimeStepDef::Auto {
                steps_per_contact: Some(n),
                approach_speed_m_s,
                ..
            } = scene.time_step
            {
                w.resolve_contacts(n, approach_speed_m_s)?;
            }
            Ok(w)
        }
        Ok(_) => Err(DembondError::Invalid(problems)),
        Err(DembondError::Invalid(ps)) => {
            for mut p in ps {
                p.path = rename_particles(&p.path, &paths);
                problems.push(p);
            }
            Err(DembondError::Invalid(problems))
        }
        Err(DembondError::TimeStepTooLarge {
            requested_s,
            critical_s,
            particle,
            limit,
        }) => {
            let variant = match scene.time_step {
                TimeStepDef::Unchecked { .. } => "Unchecked",
                _ => "Fixed",
            };
            problems.push(Problem::new(
                format!("time_step.{variant}.dt_s"),
                requested_s,
                &format!(
                    "above the critical time step {critical_s:e} s (limited by {}, {limit}); \
                     use at most {critical_s:e} s or Auto(safety: {})",
                    paths.get(particle).as_deref().unwrap_or("?"),
                    crate::engine::world::DEFAULT_SAFETY
                ),
            ));
            Err(DembondError::Invalid(problems))
        }
        Err(e) => Err(e),
    }
}

/// The scene path of each particle (`particles[2].PackingFile[17]`), for problem
/// messages: one prefix a particle source, not one string a particle (at 160,000
/// spheres the strings were 14 MB of the build's peak).
#[derive(Clone, Debug, Default)]
pub struct ParticlePaths {
    /// Each source's first particle and prefix; particle `first + k` is `prefix[k]`.
    runs: Vec<(usize, String)>,
    len: usize,
}

impl ParticlePaths {
    /// Starts a source whose particles, from particle `first` on, are `prefix[0]`,
    /// `prefix[1]`, … in order (its end is the next source's start or [`Self::end`]).
    fn start(&mut self, first: usize, prefix: String) {
        self.runs.push((first, prefix));
        self.len = first;
    }

    /// The last source ends before particle `len`: `len` particles are named.
    fn end(&mut self, len: usize) {
        self.len = len;
    }

    /// Particles named.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no particle is named.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The path of particle `i`.
    pub fn get(&self, i: usize) -> Option<String> {
        if i >= self.len {
            return None;
        }
        let r = self.runs.partition_point(|(first, _)| *first <= i) - 1;
        let (first, prefix) = &self.runs[r];
        Some(format!("{prefix}[{}]", i - first))
    }
}

/// `particles[i]` (global index, as the builder names them) → the scene's path.
fn rename_particles(path: &str, paths: &ParticlePaths) -> String {
    let mut out = String::new();
    let mut rest = path;
    while let Some(k) = rest.find("particles[") {
        out.push_str(&rest[..k]);
        let after = &rest[k + "particles[".len()..];
        let Some(end) = after.find(']') else { break };
        match after[..end]
            .parse::<usize>()
            .ok()
            .and_then(|i| paths.get(i))
        {
            Some(p) => out.push_str(&p),
            None => out.push_str(&rest[k..k + "particles[".len() + end + 1]),
        }
        rest = &after[end + 1..];
    }
    out.push_str(rest);
    out
}

fn v3(a: [f64; 3]) -> Vec3 {
    Vec3::new(a[0], a[1], a[2])
}

fn check_finite3(e: &mut Vec<Problem>, path: &str, a: &[f64; 3]) {
    for (c, x) in a.iter().enumerate() {
        if !x.is_finite() {
            e.push(Problem::new(format!("{path}[{c}]"), x, "must be finite"));
        }
    }
}

/// The builder for a scene (None when values it would refuse are present), the scene
/// path of each particle, and the problems found.
#[allow(clippy::type_complexity)]
pub fn builder(
    scene: &Scene,
    base_dir: &Path,
) -> (Option<WorldBuilder>, ParticlePaths, Vec<Problem>) {
    let (b, paths, e, _) = build_parts(scene, base_dir);
    (b, paths, e)
}

#[allow(clippy::type_complexity)]
fn build_parts(
    scene: &Scene,
    base_dir: &Path,
) -> (
    Option<WorldBuilder>,
    ParticlePaths,
    Vec<Problem>,
    HashMap<String, Vec<usize>>,
) {
    let mut e = Vec::new();
    let mut sound = true; // the builder's own checks will pass

    // Materials.
    let mut index: HashMap<&str, u16> = HashMap::new();
    let mut materials = Vec::new();
    if scene.materials.is_empty() {
        e.push(Problem::new(
            "materials",
            "[]",
            "at least one material is needed",
        ));
    }
    for (k, m) in scene.materials.iter().enumerate() {
        let mat = Material {
            density_kg_m3: m.density_kg_m3,
            young_modulus_pa: m.young_modulus_pa,
            poisson_ratio: m.poisson_ratio,
        };
        let n0 = e.len();
        mat.validate(&format!("materials[{k}]"), &mut e);
        if index.insert(m.name.as_str(), k as u16).is_some() {
            e.push(Problem::new(
                format!("materials[{k}].name"),
                &m.name,
                "defined twice",
            ));
        }
        sound &= e.len() == n0;
        materials.push(mat);
    }
    let material = |e: &mut Vec<Problem>, path: String, name: &str| -> u16 {
        match index.get(name) {
            Some(&k) => k,
            None => {
                let known: Vec<&str> = scene.materials.iter().map(|m| m.name.as_str()).collect();
                e.push(Problem::new(
                    path,
                    format!("\"{name}\""),
                    &format!("no such material (defined: {known:?})"),
                ));
                0
            }
        }
    };

    // Particles.
    let mut specs: Vec<ParticleSpec> = Vec::new();
    let mut paths = ParticlePaths::default();
    let mut tags: Vec<Option<String>> = Vec::new();
    let n_before = e.len();
    for (s, src) in scene.particles.iter().enumerate() {
        if let ParticleSource::Explicit(list) = src {
            tags.extend(list.iter().map(|p| p.tag.clone()));
        }
        let source_tag = match src {
            ParticleSource::Explicit(_) => None,
            ParticleSource::Packing(b) => b.tag.clone(),
            ParticleSource::PackingFile(f) => f.tag.clone(),
            ParticleSource::FccBlock(f) => f.tag.clone(),
        };
        // The source's path (`particles[2].PackingFile`); its particles are `[k]` of it.
        let source_path = format!(
            "particles[{s}].{}",
            match src {
                ParticleSource::Explicit(_) => "Explicit",
                ParticleSource::Packing(_) => "Packing",
                ParticleSource::PackingFile(_) => "PackingFile",
                ParticleSource::FccBlock(_) => "FccBlock",
            }
        );
        paths.start(specs.len(), source_path.clone());
        match src {
            ParticleSource::Explicit(list) => {
                for (k, p) in list.iter().enumerate() {
                    let path = format!("{source_path}[{k}]");
                    crate::check_positive(&mut e, &format!("{path}.radius_m"), p.radius_m);
                    check_finite3(&mut e, &format!("{path}.position_m"), &p.position_m);
                    check_finite3(&mut e, &format!("{path}.velocity_m_s"), &p.velocity_m_s);
                    check_finite3(
                        &mut e,
                        &format!("{path}.angular_velocity_rad_s"),
                        &p.angular_velocity_rad_s,
                    );
                    let m = material(&mut e, format!("{path}.material"), &p.material);
                    specs.push(ParticleSpec {
                        position: v3(p.position_m),
                        radius: p.radius_m,
                        material: m,
                        velocity: v3(p.velocity_m_s),
                        angular_velocity: v3(p.angular_velocity_rad_s),
                        fixed: p.fixed,
                    });
                }
            }
            ParticleSource::FccBlock(f) => {
                let path = source_path;
                crate::check_positive(&mut e, &format!("{path}.radius_m"), f.radius_m);
                check_finite3(&mut e, &format!("{path}.origin_m"), &f.origin_m);
                check_finite3(&mut e, &format!("{path}.velocity_m_s"), &f.velocity_m_s);
                if f.cells.contains(&0) {
                    e.push(Problem::new(
                        format!("{path}.cells"),
                        format!("{:?}", f.cells),
                        "every count must be ≥ 1",
                    ));
                }
                let m = material(&mut e, format!("{path}.material"), &f.material);
                let [nx, ny, nz] = f.cells;
                // Four spheres per cell, before allocating (2³² cells aborted).
                let count = 4.0 * nx as f64 * ny as f64 * nz as f64;
                if let Err(DembondError::Invalid(p)) = crate::limits::current()
                    .check_particles(&format!("{path}.cells"), count + specs.len() as f64)
                {
                    e.extend(p);
                }
                if e.len() == n_before {
                    for x in crate::pack::lattice::fcc_block(nx, ny, nz, f.radius_m) {
                        let mut p = ParticleSpec::new(x + v3(f.origin_m), f.radius_m, m);
                        p.velocity = v3(f.velocity_m_s);
                        specs.push(p);
                    }
                }
            }
            ParticleSource::PackingFile(f) => {
                let path = source_path;
                let m = material(&mut e, format!("{path}.material"), &f.material);
                check_finite3(&mut e, &format!("{path}.origin_m"), &f.origin_m);
                match packing::read_csv(&base_dir.join(&f.path)) {
                    Ok((p, vel, ang)) => {
                        for (k, (c, r)) in p.centers.into_iter().zip(p.radii).enumerate() {
                            let mut s = ParticleSpec::new(v3(c) + v3(f.origin_m), r, m);
                            if let Some(v) = &vel {
                                s.velocity = v3(v[k]);
                            }
                            if let Some(w) = &ang {
                                s.angular_velocity = v3(w[k]);
                            }
                            specs.push(s);
                        }
                    }
                    Err(msg) => e.push(Problem::new(format!("{path}.path"), &f.path, &msg)),
                }
            }
            ParticleSource::Packing(b) => {
                let path = source_path;
                packing::validate_block(b, &path, &mut e);
                let m = material(&mut e, format!("{path}.material"), &b.material);
                match packing::generate(b) {
                    Ok((c, r)) => {
                        for (c, r) in c.into_iter().zip(r) {
                            specs.push(ParticleSpec::new(v3(c) + v3(b.origin_m), r, m));
                        }
                    }
                    Err(msg) => e.push(Problem::new(path, "Packing(..)", &msg)),
                }
            }
        }
        // Every particle of a generated source carries the source's tag.
        tags.resize(specs.len(), source_tag);
    }
    paths.end(specs.len());
    if scene.particles.is_empty() {
        e.push(Problem::new("particles", "[]", "no particle source"));
    }
    sound &= e.len() == n_before;
    let n = specs.len();

    // Groups, then fixtures (kinematic velocities) and loads on them.
    let n_before = e.len();
    let groups = groups::resolve(&scene.groups, &specs, &tags, &mut e);
    let members = |e: &mut Vec<Problem>, path: String, name: &str| -> Vec<usize> {
        match groups.get(name) {
            Some(m) => m.clone(),
            None => {
                let mut known: Vec<&String> = groups.keys().collect();
                known.sort();
                e.push(Problem::new(
                    path,
                    format!("\"{name}\""),
                    &format!("no such group (defined: {known:?})"),
                ));
                Vec::new()
            }
        }
    };
    for (k, g) in scene.outputs.groups.iter().enumerate() {
        members(&mut e, format!("outputs.groups[{k}]"), g);
    }
    for (k, f) in scene.fixtures.iter().enumerate() {
        let path = format!("fixtures[{k}]");
        check_finite3(&mut e, &format!("{path}.velocity_m_s"), &f.velocity_m_s);
        check_finite3(
            &mut e,
            &format!("{path}.angular_velocity_rad_s"),
            &f.angular_velocity_rad_s,
        );
        for i in members(&mut e, format!("{path}.group"), &f.group) {
            let s = &mut specs[i];
            s.fixed = true;
            s.velocity = v3(f.velocity_m_s);
            s.angular_velocity = v3(f.angular_velocity_rad_s);
        }
    }
    let mut external_force = None;
    let mut external_torque = None;
    for (k, l) in scene.loads.iter().enumerate() {
        let path = format!("loads[{k}]");
        check_finite3(&mut e, &format!("{path}.force_n"), &l.force_n);
        check_finite3(&mut e, &format!("{path}.torque_n_m"), &l.torque_n_m);
        let m = members(&mut e, format!("{path}.group"), &l.group);
        let f = external_force.get_or_insert_with(|| vec![Vec3::zeros(); n]);
        for &i in &m {
            f[i] += v3(l.force_n);
        }
        if l.torque_n_m != [0.0; 3] {
            let t = external_torque.get_or_insert_with(|| vec![Vec3::zeros(); n]);
            for &i in &m {
                t[i] += v3(l.torque_n_m);
            }
        }
    }
    sound &= e.len() == n_before;

    // Plates.
    let n_before = e.len();
    let mut plates = Vec::new();
    for (k, p) in scene.plates.iter().enumerate() {
        let path = format!("plates[{k}]");
        check_finite3(&mut e, &format!("{path}.center_m"), &p.center_m);
        for (c, h) in p.half_extents_m.iter().enumerate() {
            crate::check_positive(&mut e, &format!("{path}.half_extents_m[{c}]"), *h);
        }
        crate::check_non_negative(&mut e, &format!("{path}.friction"), p.friction);
        if let Some(z) = p.damping_ratio {
            crate::check_range(&mut e, &format!("{path}.damping_ratio"), z, 0.0, 1.0);
        }
        if let Some(r) = p.restitution {
            if !(r.is_finite() && r > 0.0 && r <= 1.0) {
                e.push(Problem::new(
                    format!("{path}.restitution"),
                    r,
                    "must be in (0, 1]",
                ));
            }
            if let Some(z) = p.damping_ratio {
                e.push(Problem::new(
                    format!("{path}.damping_ratio"),
                    z,
                    "give damping_ratio or restitution, not both",
                ));
            }
        }
        let m = material(&mut e, format!("{path}.material"), &p.material);
        let motion = match p.motion {
            MotionDef::Fixed => PlateMotion::Fixed,
            MotionDef::Velocity { velocity_m_s } => {
                check_finite3(
                    &mut e,
                    &format!("{path}.motion.Velocity.velocity_m_s"),
                    &velocity_m_s,
                );
                PlateMotion::Velocity(velocity_m_s)
            }
            MotionDef::ForceControlled {
                axis,
                target_force_n,
                gain_m_per_n_s,
                max_speed_m_s,
            } => {
                let mp = format!("{path}.motion.ForceControlled");
                if axis > 2 {
                    e.push(Problem::new(
                        format!("{mp}.axis"),
                        axis,
                        "must be 0, 1 or 2",
                    ));
                }
                if !target_force_n.is_finite() {
                    e.push(Problem::new(
                        format!("{mp}.target_force_n"),
                        target_force_n,
                        "must be finite",
                    ));
                }
                crate::check_non_negative(&mut e, &format!("{mp}.gain_m_per_n_s"), gain_m_per_n_s);
                crate::check_positive(&mut e, &format!("{mp}.max_speed_m_s"), max_speed_m_s);
                PlateMotion::ForceControlled {
                    axis: axis.min(2),
                    target_force_n,
                    gain_m_per_n_s,
                    max_speed_m_s,
                }
            }
        };
        let mut plate = Plate::new(&p.name, v3(p.center_m), v3(p.half_extents_m), motion, m);
        plate.contact.friction = p.friction;
        plate.contact.damping_ratio = p.damping_ratio.unwrap_or(if p.restitution.is_some() {
            0.0
        } else {
            DEFAULT_PLATE_DAMPING_RATIO
        });
        plate.contact.restitution = p.restitution;
        plate.contact.rigid = p.rigid;
        plate.jaw = p.jaw;
        plates.push(plate);
    }
    sound &= e.len() == n_before;

    // Laws, effects, time step.
    let n_before = e.len();
    scene.contact.validate("contact", &mut e);
    if let Some(b) = &scene.bond {
        b.validate("bond", &mut e);
    }
    scene.effects.validate("effects", &mut e);
    let time_step = match scene.time_step {
        TimeStepDef::Auto {
            safety,
            steps_per_contact,
            approach_speed_m_s,
        } => {
            if !(safety.is_finite() && safety > 0.0 && safety <= 1.0) {
                e.push(Problem::new(
                    "time_step.Auto.safety",
                    safety,
                    "must be in (0, 1]",
                ));
            }
            if let Some(n) = steps_per_contact
                && !(n.is_finite() && n >= 1.0)
            {
                e.push(Problem::new(
                    "time_step.Auto.steps_per_contact",
                    n,
                    "must be a finite number ≥ 1",
                ));
            }
            if let Some(v) = approach_speed_m_s {
                crate::check_positive(&mut e, "time_step.Auto.approach_speed_m_s", v);
            }
            TimeStep::Auto { safety }
        }
        TimeStepDef::Fixed { dt_s } => {
            crate::check_positive(&mut e, "time_step.Fixed.dt_s", dt_s);
            TimeStep::Fixed(dt_s)
        }
        TimeStepDef::Unchecked { dt_s } => {
            crate::check_positive(&mut e, "time_step.Unchecked.dt_s", dt_s);
            TimeStep::Unchecked(dt_s)
        }
    };
    if let Some(s) = scene.skin_m {
        crate::check_positive(&mut e, "skin_m", s);
    }
    crate::check_non_negative(&mut e, "max_initial_overlap", scene.max_initial_overlap);
    scene.checks.validate("checks", &mut e);
    if scene
        .checks
        .allows(crate::engine::sanity::Allow::StartOverlap)
        && scene.max_initial_overlap != default_max_overlap()
    {
        e.push(Problem::new(
            "max_initial_overlap",
            scene.max_initial_overlap,
            "has no effect with `checks: (allow: [start_overlap])`: give one or the other",
        ));
    }
    sound &= e.len() == n_before;

    // Stop and outputs: the scene's own.
    let st = &scene.stop;
    if st.time_s.is_none() && st.steps.is_none() {
        e.push(Problem::new(
            "stop",
            "(time_s: None, steps: None)",
            "give time_s or steps (or both): a run needs an end",
        ));
    }
    if let Some(t) = st.time_s {
        crate::check_positive(&mut e, "stop.time_s", t);
    }
    if st.steps == Some(0) {
        e.push(Problem::new("stop.steps", 0, "must be ≥ 1"));
    }
    if let Some(k) = st.kinetic_energy_below_j {
        crate::check_positive(&mut e, "stop.kinetic_energy_below_j", k);
    }
    if let Some(r) = st.bond_stress_ratio_above {
        if !(r.is_finite() && r > 0.0 && r <= 1.0) {
            e.push(Problem::new(
                "stop.bond_stress_ratio_above",
                r,
                "must be in (0, 1]",
            ));
        }
        if scene.bond.is_none() || !scene.effects.bonds {
            e.push(Problem::new(
                "stop.bond_stress_ratio_above",
                r,
                "the scene has no bonds (needs a bond block and effects.bonds: true)",
            ));
        }
    }
    let o = &scene.outputs;
    if o.every_steps == 0 {
        e.push(Problem::new("outputs.every_steps", 0, "must be ≥ 1"));
    }
    if o.vtk_every_steps == Some(0) {
        e.push(Problem::new("outputs.vtk_every_steps", 0, "must be ≥ 1"));
    }
    for (k, &i) in o.particles.iter().enumerate() {
        if i >= n {
            e.push(Problem::new(
                format!("outputs.particles[{k}]"),
                i,
                &format!("no such particle ({n} in the scene)"),
            ));
        }
    }
    for (k, &[i, j]) in o.pairs.iter().enumerate() {
        if i >= n || j >= n || i == j {
            e.push(Problem::new(
                format!("outputs.pairs[{k}]"),
                format!("({i}, {j})"),
                &format!("needs two different particles below {n}"),
            ));
        }
    }

    // Particles against the walls.
    if sound && !plates.is_empty() {
        walls(&specs, &paths, &plates, &mut e);
    }

    let b = sound.then(|| WorldBuilder {
        materials,
        particles: specs,
        plates,
        law: scene.contact,
        bond: scene.bond,
        effects: scene.effects,
        time_step,
        skin_m: scene.skin_m,
        pair_source: scene.pair_source,
        max_initial_overlap: scene.max_initial_overlap,
        sanity: scene.checks.clone(),
        external_force,
        external_torque,
        ..WorldBuilder::default()
    });
    (b, paths, e, groups)
}

/// A particle whose centre lies inside a plate, or (with two plates or more) outside
/// the box the plates span, can never be held by them.
fn walls(specs: &[ParticleSpec], paths: &ParticlePaths, plates: &[Plate], e: &mut Vec<Problem>) {
    let mut lo = Vec3::repeat(f64::INFINITY);
    let mut hi = Vec3::repeat(f64::NEG_INFINITY);
    for p in plates {
        lo = lo.inf(&(p.center - p.half_extents));
        hi = hi.sup(&(p.center + p.half_extents));
    }
    let mut reported = 0;
    let mut more = 0;
    for (k, s) in specs.iter().enumerate() {
        let x = s.position;
        let inside_plate = plates.iter().find(|p| {
            let d = (x - p.center).abs();
            (0..3).all(|c| d[c] < p.half_extents[c])
        });
        let msg = if let Some(p) = inside_plate {
            Some(format!("centre inside plate \"{}\"", p.name))
        } else if plates.len() >= 2 && (0..3).any(|c| x[c] < lo[c] || x[c] > hi[c]) {
            Some(format!(
                "outside every wall: the plates span [{:e}, {:e}] × [{:e}, {:e}] × [{:e}, {:e}] m",
                lo.x, hi.x, lo.y, hi.y, lo.z, hi.z
            ))
        } else {
            None
        };
        if let Some(m) = msg {
            if reported < 20 {
                let path = paths.get(k).unwrap_or_else(|| format!("particles[{k}]"));
                e.push(Problem::new(
                    format!("{path}.position_m"),
                    format!("({:e}, {:e}, {:e})", x.x, x.y, x.z),
                    &m,
                ));
                reported += 1;
            } else {
                more += 1;
            }
        }
    }
    if more > 0 {
        e.push(Problem::new(
            "particles",
            format!("{more} more"),
            "further particles outside the walls (not listed)",
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::ParticlePaths;

    /// Each particle is named by its source and its place in it, past sources of no
    /// particle, as one string a particle named them.
    #[test]
    fn particle_paths_name_each_particle_in_its_source() {
        let mut p = ParticlePaths::default();
        let sources = [
            ("particles[0].Explicit", 2),
            ("particles[1].Packing", 0),
            ("particles[2].PackingFile", 3),
            ("particles[3].FccBlock", 0),
        ];
        let mut want = Vec::new();
        for (prefix, n) in sources {
            p.start(want.len(), prefix.to_string());
            for k in 0..n {
                want.push(format!("{prefix}[{k}]"));
            }
        }
        p.end(want.len());
        assert_eq!(p.len(), want.len());
        for (i, w) in want.iter().enumerate() {
            assert_eq!(p.get(i).as_deref(), Some(w.as_str()), "particle {i}");
        }
        assert_eq!(p.get(want.len()), None);
        assert!(ParticlePaths::default().get(0).is_none());
    }
}
