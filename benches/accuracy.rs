//! What accuracy costs (issue 6).
//!
//! 1. Contact-law accuracy: a head-on Hertz impact of two equal concrete spheres
//!    (R = 1 mm, 2 × 0.5 m/s) at time steps of 0.05 … 1 × the critical step; errors of
//!    peak force, largest overlap, contact duration and restitution against the closed
//!    form (`elastic_impact`) and the requested e. Printed as a markdown table.
//! 2. Accuracy against cost of the cylinder compression: one knob at a time around the
//!    default preset's values (particle radius 1.25 mm, safety 0.5, loading rate
//!    0.3 m/s, skin 0.1 R, no density scaling), on a reduced specimen (30 mm high,
//!    10 mm radius: the full 80 × 25 mm one takes 3 minutes a run here and ~6× that
//!    at the reference's knobs), plus one reference run with the finest numerics
//!    (safety 0.25, 0.1 m/s). Each run's
//!    strength, strain at peak, Young's modulus, Poisson's ratio, wall time and
//!    particle-steps per second, with the error of each figure against the reference;
//!    written to `docs/data/accuracy_cost.csv`, plotted to `docs/accuracy_cost.png`.
//!
//! 3. Error against steps per contact for impacts at 0.5, 5 and 20 m/s (the table of
//!    docs/accuracy-cost.md §3).
//!
//! `cargo bench --bench accuracy` (all parts). `DEMBOND_ACCURACY=hertz`,
//! `resolution` or `cylinder` runs one part; `DEMBOND_ACCURACY_RADII=1.0,0.75` sets the radii (mm) of
//! the radius knob besides the baseline's 1.25 (default `1.0`).

use dembond::engine::contact::hertz_mindlin::elastic_impact;
use dembond::engine::contact::{ContactModel, HertzMindlin};
use dembond::engine::effects::Effects;
use dembond::engine::model::{Material, effective_young_modulus};
use dembond::engine::state::Vec3;
use dembond::engine::world::{ParticleSpec, TimeStep, WorldBuilder};
use dembond::io::plot::{LegendPos, LineChart, Rgb, Series, pareto_front};
use dembond::lab::cylinder::{self, CylinderTest, Specimen, Summary};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

const R: f64 = 1e-3;
const V: f64 = 0.5;

struct Impact {
    dt: f64,
    critical: f64,
    contact_steps: u64,
    peak_force: f64,
    max_overlap: f64,
    duration: f64,
    restitution: f64,
}

fn impact(e: f64, safety: f64) -> Impact {
    impact_with(e, V, TimeStep::Auto { safety })
}

/// Two spheres meeting head-on, each at `v_each` (m/s), with the time step `rule`.
fn impact_with(e: f64, v_each: f64, rule: TimeStep) -> Impact {
    let mut b = WorldBuilder::new();
    let m = b.material(Material::THESIS_CONCRETE);
    let gap = 0.01 * R;
    let mut p = ParticleSpec::new(Vec3::new(-R - gap, 0.0, 0.0), R, m);
    p.velocity = Vec3::new(v_each, 0.0, 0.0);
    b.particle(p);
    let mut q = ParticleSpec::new(Vec3::new(R + gap, 0.0, 0.0), R, m);
    q.velocity = Vec3::new(-v_each, 0.0, 0.0);
    b.particle(q);
    b.law = ContactModel::HertzMindlin(HertzMindlin {
        restitution: e,
        friction: 0.0,
        rolling_friction: 0.0,
        twisting_friction: 0.0,
    });
    b.effects = Effects {
        friction: false,
        bonds: false,
        plates: false,
        ..Effects::default()
    };
    b.time_step = rule;
    let mut w = b.build().unwrap();
    let mut out = Impact {
        dt: w.dt(),
        critical: w.critical().critical_s,
        contact_steps: 0,
        peak_force: 0.0,
        max_overlap: 0.0,
        duration: 0.0,
        restitution: 0.0,
    };
    let mut touched = false;
    for _ in 0..10_000_000 {
        w.step().unwrap();
        let f = w.state().force[1].norm();
        let d = (w.state().position[1] - w.state().position[0]).norm();
        out.peak_force = out.peak_force.max(f);
        out.max_overlap = out.max_overlap.max(2.0 * R - d);
        if f > 0.0 {
            touched = true;
            out.contact_steps += 1;
            out.duration += w.dt();
        } else if touched {
            break;
        }
    }
    out.restitution = (w.state().velocity[1].x - w.state().velocity[0].x) / (2.0 * v_each);
    out
}

/// Error against steps per contact, for impacts at 0.5, 5 and 20 m/s (relative
/// speed): the step is the closed-form contact time over N, as
/// `Auto(steps_per_contact: N, approach_speed_m_s: v)` sets it.
fn resolution_table() -> String {
    let c = Material::THESIS_CONCRETE;
    let mass = c.density_kg_m3 * 4.0 / 3.0 * std::f64::consts::PI * R.powi(3);
    let e_star = effective_young_modulus(&c, &c);
    let mut s = String::from(
        "| approach speed (m/s) | N asked | dt (s) | steps in contact | peak force error | overlap error | e = 0.5: e error |\n\
         |---|---|---|---|---|---|---|\n",
    );
    for v in [0.5, 5.0, 20.0] {
        let (dmax, fmax, tc) = elastic_impact(R / 2.0, mass / 2.0, e_star, v);
        for n in [5.0, 8.0, 10.0, 15.0, 20.0, 40.0] {
            let dt = tc / n;
            let el = impact_with(1.0, 0.5 * v, TimeStep::Unchecked(dt));
            let d = impact_with(0.5, 0.5 * v, TimeStep::Unchecked(dt));
            let _ = writeln!(
                s,
                "| {v} | {n} | {dt:.3e} | {} | {:+.2} % | {:+.2} % | {:+.2} % |",
                el.contact_steps,
                pct(el.peak_force, fmax),
                pct(el.max_overlap, dmax),
                pct(d.restitution, 0.5),
            );
        }
    }
    s
}

fn pct(a: f64, b: f64) -> f64 {
    100.0 * (a - b) / b
}

fn hertz_table() -> String {
    let c = Material::THESIS_CONCRETE;
    let mass = c.density_kg_m3 * 4.0 / 3.0 * std::f64::consts::PI * R.powi(3);
    let (dmax, fmax, tc) = elastic_impact(
        R / 2.0,
        mass / 2.0,
        effective_young_modulus(&c, &c),
        2.0 * V,
    );
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Hertz impact, two concrete spheres R = 1 mm at 2 × {V} m/s: F_max {fmax:.4e} N, \
         δ_max {dmax:.4e} m, t_c {tc:.4e} s (closed form)\n"
    );
    s.push_str(
        "| safety | dt (s) | steps in contact | peak force error | overlap error | duration error | e = 1: e error | e = 0.5: e error |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for safety in [0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9, 1.0] {
        let el = impact(1.0, safety);
        let d = impact(0.5, safety);
        let _ = writeln!(
            s,
            "| {safety} | {:.3e} | {} | {:+.2} % | {:+.2} % | {:+.2} % | {:+.3} % | {:+.2} % |",
            el.dt,
            el.contact_steps,
            pct(el.peak_force, fmax),
            pct(el.max_overlap, dmax),
            pct(el.duration, tc),
            pct(el.restitution, 1.0),
            pct(d.restitution, 0.5),
        );
        if safety == 1.0 {
            let _ = writeln!(
                s,
                "\ncritical step {:.4e} s (t_c / critical = {:.2})",
                el.critical,
                tc / el.critical
            );
        }
    }
    s
}

/// One cylinder run of the grid.
struct Run {
    knob: &'static str,
    value: f64,
    test: CylinderTest,
    summary: Summary,
}

/// The reduced specimen; the strain cap is raised to 0.02 so every run gets past its
/// peak (the 1 mm specimen peaks near the preset's cap of 0.01).
fn small(mut t: CylinderTest) -> CylinderTest {
    t.specimen_height_m = 30e-3;
    t.specimen_radius_m = 10e-3;
    t.max_strain = 0.02;
    t
}

fn run_one(
    knob: &'static str,
    value: f64,
    t: CylinderTest,
    specimens: &mut BTreeMap<u64, Specimen>,
) -> Run {
    let key = (t.particle_radius_m * 1e9).round() as u64;
    let s = specimens
        .entry(key)
        .or_insert_with(|| cylinder::make_specimen(&t).expect("packing"));
    let out = cylinder::run(&t, s, &mut ()).expect("cylinder run");
    let sm = out.summary;
    eprintln!(
        "{knob:>8} = {value:<6}: {} particles, {} steps, {:.2} MPa at {:.5}, E {:.2} GPa, ν {:.3}, \
         {:.1} s ({:.2e} particle-steps/s), {}",
        sm.particles,
        sm.steps,
        sm.peak_stress_pa / 1e6,
        sm.strain_at_peak,
        sm.young_modulus_pa / 1e9,
        sm.poisson_ratio,
        sm.wall_s,
        sm.particle_steps_per_s,
        sm.stop_reason
    );
    Run {
        knob,
        value,
        test: t,
        summary: sm,
    }
}

fn cylinder_study(radii: &[f64]) -> String {
    let base = small(CylinderTest::preset("thesis-parameters").unwrap());
    let mut specimens = BTreeMap::new();
    let mut runs = Vec::new();
    let mut reference = base.clone();
    reference.time_step_safety = 0.25;
    reference.loading_rate_m_s = 0.1;
    runs.push(run_one("reference", 0.0, reference, &mut specimens));
    runs.push(run_one("baseline", 0.0, base.clone(), &mut specimens));
    for v in [0.25, 0.9] {
        let mut t = base.clone();
        t.time_step_safety = v;
        runs.push(run_one("safety", v, t, &mut specimens));
    }
    for v in [0.1, 1.0] {
        let mut t = base.clone();
        t.loading_rate_m_s = v;
        runs.push(run_one("rate", v, t, &mut specimens));
    }
    for v in [0.05, 0.3] {
        let mut t = base.clone();
        t.skin_over_radius = v;
        runs.push(run_one("skin", v, t, &mut specimens));
    }
    for v in [10.0, 100.0] {
        let mut t = base.clone();
        t.density_scale = v;
        runs.push(run_one("density", v, t, &mut specimens));
    }
    for &r in radii {
        let mut t = base.clone();
        t.particle_radius_m = r * 1e-3;
        runs.push(run_one("radius", r, t, &mut specimens));
    }

    let r0 = &runs[0].summary;
    let err = |a: f64, b: f64| 100.0 * (a - b).abs() / b.abs();
    let mut csv = String::from(
        "knob,value,particle_radius_mm,time_step_safety,loading_rate_m_s,skin_over_radius,density_scale,\
         particles,steps,dt_s,strength_mpa,strain_at_peak,young_modulus_gpa,poisson_ratio,wall_s,\
         particle_steps_per_s,err_strength_pct,err_strain_at_peak_pct,err_young_pct,err_poisson_pct\n",
    );
    let mut md = String::from(
        "| run | particles | steps | strength (MPa) | strain at peak | E (GPa) | ν | wall (s) | particle-steps/s | err strength | err strain | err E | err ν |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut points = Vec::new();
    for r in &runs {
        let (t, s) = (&r.test, &r.summary);
        let e = [
            err(s.peak_stress_pa, r0.peak_stress_pa),
            err(s.strain_at_peak, r0.strain_at_peak),
            err(s.young_modulus_pa, r0.young_modulus_pa),
            err(s.poisson_ratio, r0.poisson_ratio),
        ];
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{:e},{:.4},{:.6},{:.4},{:.4},{:.2},{:.4e},{:.3},{:.3},{:.3},{:.3}",
            r.knob,
            r.value,
            t.particle_radius_m * 1e3,
            t.time_step_safety,
            t.loading_rate_m_s,
            t.skin_over_radius,
            t.density_scale,
            s.particles,
            s.steps,
            s.dt_s,
            s.peak_stress_pa / 1e6,
            s.strain_at_peak,
            s.young_modulus_pa / 1e9,
            s.poisson_ratio,
            s.wall_s,
            s.particle_steps_per_s,
            e[0],
            e[1],
            e[2],
            e[3]
        );
        let name = match r.knob {
            "reference" | "baseline" => r.knob.to_string(),
            k => format!("{k} {}", r.value),
        };
        let _ = writeln!(
            md,
            "| {name} | {} | {} | {:.2} | {:.5} | {:.2} | {:.3} | {:.1} | {:.2e} | {:.1} % | {:.1} % | {:.1} % | {:.1} % |",
            s.particles,
            s.steps,
            s.peak_stress_pa / 1e6,
            s.strain_at_peak,
            s.young_modulus_pa / 1e9,
            s.poisson_ratio,
            s.wall_s,
            s.particle_steps_per_s,
            e[0],
            e[1],
            e[2],
            e[3]
        );
        if r.knob != "reference" {
            // An error of exactly zero (a knob that does not change the result) is
            // drawn at 0.01 % on the log axis.
            points.push((name, s.wall_s, e[0].max(0.01)));
        }
    }
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs");
    std::fs::create_dir_all(dir.join("data")).unwrap();
    std::fs::write(dir.join("data/accuracy_cost.csv"), &csv).unwrap();

    // The Pareto front over the numerical knobs only: a radius run is another
    // specimen (its "error" is the resolution effect), drawn but not on the front.
    let xy: Vec<(f64, f64)> = points
        .iter()
        .filter(|p| !p.0.starts_with("radius"))
        .map(|p| (p.1, p.2))
        .collect();
    let front = pareto_front(&xy);
    let mut chart = LineChart::new(
        "Cylinder compression: strength error against wall time (30 × 10 mm specimen)",
        "wall time [s]",
        "strength error vs reference [%]",
    )
    .log_axes(true, true);
    chart = chart.with(
        Series::line_points("Pareto front (numerical knobs)", front)
            .color(Rgb(0, 0, 0))
            .width(1),
    );
    for knob in ["baseline", "safety", "rate", "skin", "density", "radius"] {
        let pts: Vec<(f64, f64)> = points
            .iter()
            .filter(|p| p.0.split(' ').next() == Some(knob))
            .map(|p| (p.1, p.2))
            .collect();
        let label = match knob {
            "baseline" => "baseline = default preset's knobs".to_string(),
            "radius" => "radius 1.0, 0.75 mm (resolution, not on the front)".to_string(),
            k => k.to_string(),
        };
        chart = chart.with(Series::scatter(label, pts).width(4));
    }
    chart.legend = LegendPos::LowerLeft;
    chart.x_range = Some((0.3, 300.0));
    chart.y_range = Some((0.005, 100.0));
    chart.save_png(dir.join("accuracy_cost.png")).unwrap();
    md
}

fn main() {
    // Criterion-style flags from `cargo bench` are ignored.
    let part = std::env::var("DEMBOND_ACCURACY").unwrap_or_else(|_| "all".into());
    if part == "all" || part == "hertz" {
        let t0 = std::time::Instant::now();
        println!("{}", hertz_table());
        eprintln!("Hertz table in {:.1} s", t0.elapsed().as_secs_f64());
    }
    if part == "all" || part == "resolution" {
        println!("{}", resolution_table());
    }
    if part == "all" || part == "cylinder" {
        let radii: Vec<f64> = std::env::var("DEMBOND_ACCURACY_RADII")
            .unwrap_or_else(|_| "1.0".into())
            .split(',')
            .map(|s| s.trim().parse().expect("radius in mm"))
            .collect();
        let t0 = std::time::Instant::now();
        let md = cylinder_study(&radii);
        println!("{md}");
        println!(
            "cylinder study in {:.0} s; docs/data/accuracy_cost.csv, docs/accuracy_cost.png",
            t0.elapsed().as_secs_f64()
        );
    }
}
