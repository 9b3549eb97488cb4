//! The `dembond` command line: thin, it calls the experiments and scene runs.

pub mod interrupt;
pub mod manifest;
pub mod pack;
pub mod run_folder;
#[cfg(feature = "mpi")]
mod split;

use manifest::Manifest;
use run_folder::RunFolder;

use crate::lab::cylinder::{self, CylinderTest};
use crate::lab::cylinder_output::ProgressFn;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "dembond",
    version,
    about = "Discrete element method for bonded-particle materials"
)]
struct Cli {
    /// Worker threads (default: all cores; at most 256 or 4 per core).
    #[arg(long, global = true)]
    threads: Option<usize>,
    /// Refuse packings, scenes and tests estimated above this many particles.
    #[arg(long, global = true, default_value_t = crate::limits::DEFAULT.max_particles)]
    max_particles: f64,
    /// Refuse runs estimated to need more steps than this to reach their stop rule.
    #[arg(long, global = true, default_value_t = crate::limits::DEFAULT.max_steps)]
    max_steps: f64,
    /// Refuse runs whose outputs are estimated above this many GB.
    #[arg(long, global = true, default_value_t = crate::limits::DEFAULT.max_output_bytes / 1e9)]
    max_output_gb: f64,
    /// Refuse runs that would write more VTK frames than this.
    #[arg(long, global = true, default_value_t = crate::limits::DEFAULT.max_frames)]
    max_frames: f64,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Uniaxial compression of the concrete cylinder (thesis chapters 5–6).
    Cylinder(CylinderArgs),
    /// The Brazilian (splitting) test: a disc loaded across a diameter between two
    /// flat plates; tensile strength σt = 2P/(πDt) (docs/lab.md).
    Brazilian(BrazilianArgs),
    /// Triaxial compression of the cylinder in a flexible membrane at each confining
    /// pressure given; with several, the failure envelope (docs/lab.md).
    Triaxial(TriaxialArgs),
    /// A parametric study: the cylinder test at each value of λ or MAXGAP, with the
    /// results table and plots (docs/lab.md).
    Sweep(SweepArgs),
    /// Generate a packing.
    Pack(crate::cli::pack::PackArgs),
    /// Run a scene file (RON; see docs/scenes.md).
    Run(RunArgs),
    /// Calibrate bond parameters to target concrete properties (docs/calibration.md).
    Calibrate(CalibrateArgs),
}

/// The preset a cylinder test starts from and the two options every command that
/// runs one takes.
#[derive(clap::Args)]
struct PresetArgs {
    /// Preset: default (radius 1.25 mm, 0.3 mm/ms, a few minutes; parameters
    /// calibrated at that radius to the thesis's targets), thesis-parameters (the same
    /// with the thesis's Table 11-13 parameters), paper (radius 0.75 mm, 0.03 mm/ms, as
    /// the thesis), quick (a small specimen, seconds).
    /// [default: default]
    #[arg(long)]
    preset: Option<String>,
    /// Particle radius (mm).
    #[arg(long)]
    radius_mm: Option<f64>,
    /// Loading rate of the top plate (mm/ms = m/s).
    #[arg(long)]
    rate_mm_per_ms: Option<f64>,
    /// Bond moment-contribution factor β̄ (0-1) in both failure criteria, PFC 5's
    /// pb_mcf [default: 1, the thesis's bond].
    #[arg(long)]
    moment_factor: Option<f64>,
    /// Bond friction angle φ̄ (degrees): shear strength c̄ − σ tan φ̄, PFC 5's pb_fa
    /// [default: 0, the thesis's bond].
    #[arg(long)]
    bond_friction_deg: Option<f64>,
    /// Bond tensile strength σ̄c (MPa), PFC 5's pb_ten [default: the preset's].
    #[arg(long)]
    bond_tensile_mpa: Option<f64>,
    /// Bond shear strength τ̄c (MPa); with --bond-friction-deg it is the cohesion c̄,
    /// PFC 5's pb_coh [default: the preset's].
    #[arg(long)]
    bond_cohesion_mpa: Option<f64>,
    /// Bond modulus G_b (GPa): k̄n = G_b / (r_a + r_b) [default: the preset's].
    #[arg(long)]
    bond_modulus_gpa: Option<f64>,
    /// Bond stiffness ratio k̄s/k̄n [default: the preset's].
    #[arg(long)]
    bond_stiffness_ratio: Option<f64>,
    /// Particles' Young's modulus (GPa), which sets the contact springs [default: the
    /// preset's].
    #[arg(long)]
    particle_modulus_gpa: Option<f64>,
    /// Physics checks to turn off (docs/reliability.md), comma-separated; an allowed
    /// above-critical step becomes a warning in the summary.
    #[arg(long, value_enum, value_delimiter = ',')]
    allow: Vec<AllowArg>,
    /// Which source lists the candidate pairs: rapier (rapier's broad phase over a
    /// body per particle), bvh (parry's BVH) or grid (a grid of cells, in parallel).
    /// The same pairs with any, so the same results; bvh and grid hold no rapier
    /// bodies, so less memory (docs/performance.md) [default: rapier].
    #[arg(long, value_enum)]
    pair_source: Option<PairSourceArg>,
}

/// `--pair-source`: [`crate::engine::pairs::PairSourceKind`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum PairSourceArg {
    Rapier,
    Bvh,
    Grid,
}

impl PairSourceArg {
    fn kind(self) -> crate::engine::pairs::PairSourceKind {
        use crate::engine::pairs::PairSourceKind;
        match self {
            PairSourceArg::Rapier => PairSourceKind::Rapier,
            PairSourceArg::Bvh => PairSourceKind::Bvh,
            PairSourceArg::Grid => PairSourceKind::Grid,
        }
    }
}

/// `--allow`: the physics sanity checks ([`crate::engine::sanity::Allow`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum AllowArg {
    /// Start-up overlaps deeper than the accepted fraction of the radius.
    StartOverlap,
    /// A particle moving more than half the skin and 5 % of its radius in one step.
    FastParticles,
    /// Kinetic energy growing past the energy put in (an unstable integration).
    EnergyGrowth,
    /// A time step above the critical step of contacts formed during the run.
    AboveCritical,
}

impl AllowArg {
    fn check(self) -> crate::engine::sanity::Allow {
        use crate::engine::sanity::Allow;
        match self {
            AllowArg::StartOverlap => Allow::StartOverlap,
            AllowArg::FastParticles => Allow::FastParticles,
            AllowArg::EnergyGrowth => Allow::EnergyGrowth,
            AllowArg::AboveCritical => Allow::AboveCritical,
        }
    }
}

/// Adds the `--allow` checks to `allow`, each once.
fn add_allowed(allow: &mut Vec<crate::engine::sanity::Allow>, args: &[AllowArg]) {
    for a in args {
        if !allow.contains(&a.check()) {
            allow.push(a.check());
        }
    }
}

impl PresetArgs {
    /// The preset's test with the particle radius and loading rate given.
    fn test(&self) -> crate::Result<CylinderTest> {
        let mut t = CylinderTest::preset(self.preset.as_deref().unwrap_or("default"))?;
        self.apply(&mut t);
        Ok(t)
    }

    /// Applies the options given (other than the preset) to `t`.
    fn apply(&self, t: &mut CylinderTest) {
        if let Some(r) = self.radius_mm {
            t.particle_radius_m = r * 1e-3;
        }
        if let Some(v) = self.rate_mm_per_ms {
            t.loading_rate_m_s = v;
        }
        if let Some(b) = self.moment_factor {
            t.bond.moment_factor = b;
        }
        if let Some(f) = self.bond_friction_deg {
            t.bond.friction_angle_deg = f;
        }
        if let Some(s) = self.bond_tensile_mpa {
            t.bond.tensile_strength_pa = s * 1e6;
        }
        if let Some(c) = self.bond_cohesion_mpa {
            t.bond.shear_strength_pa = c * 1e6;
        }
        if let Some(g) = self.bond_modulus_gpa {
            t.bond.modulus_pa = g * 1e9;
        }
        if let Some(r) = self.bond_stiffness_ratio {
            t.bond.stiffness_ratio = r;
        }
        if let Some(e) = self.particle_modulus_gpa {
            t.particle.young_modulus_pa = e * 1e9;
        }
        add_allowed(&mut t.checks.allow, &self.allow);
        if let Some(k) = self.pair_source {
            t.pair_source = k.kind();
        }
    }
}

/// The end of a calibration trial's progress line: the Brazilian result and, when
/// either test was not quasi-static, a warning.
fn trial_note(m: &crate::lab::calibrate::Measured) -> String {
    let dynamic = if m.quasi_static() {
        String::new()
    } else {
        format!(
            "; NOT quasi-static: plates {:.1} % apart (rms){}; try a slower --rate-mm-per-ms",
            100.0 * m.plate_force_imbalance_rms,
            m.tensile_plate_force_imbalance_rms
                .map_or(String::new(), |v| format!(
                    ", the disc's {:.1} %",
                    100.0 * v
                ))
        )
    };
    tensile_note(m) + &dynamic
}

/// A calibration trial's Brazilian result: strength, ratio and where the disc broke.
fn tensile_note(m: &crate::lab::calibrate::Measured) -> String {
    match (m.tensile_strength_pa, m.tensile_near_plates_fraction) {
        (Some(bts), near) => format!(
            ", σt {:.2} MPa (UCS/σt {:.2}; {:.0} % of its broken bonds near a plate)",
            bts / 1e6,
            m.strength_pa / bts,
            100.0 * near.unwrap_or(f64::NAN)
        ),
        (None, _) => String::new(),
    }
}

#[derive(clap::Args)]
struct CalibrateArgs {
    /// The cylinder test calibrated (its bonds are the starting guess).
    #[command(flatten)]
    preset: PresetArgs,
    /// Target uniaxial strength (MPa).
    #[arg(long)]
    strength_mpa: Option<f64>,
    /// Target Young's modulus (GPa).
    #[arg(long)]
    young_gpa: Option<f64>,
    /// Target Poisson's ratio.
    #[arg(long)]
    poisson: Option<f64>,
    /// Target strain at peak.
    #[arg(long)]
    strain_at_peak: Option<f64>,
    /// Target Brazilian tensile strength σt = 2P/(πDt) (MPa): each trial then runs a
    /// disc beside the cylinder and moves σ̄c and c̄ apart. A disc splits (rather than
    /// crushing at its loading points, which no σ̄c changes) only with a bond friction
    /// angle: give --bond-friction-deg (docs/lab.md).
    #[arg(long)]
    tensile_mpa: Option<f64>,
    /// The full-size disc's diameter (mm) for --tensile-mpa; the small trials scale it
    /// with the small cylinder.
    #[arg(long, default_value_t = 50.0)]
    disc_diameter_mm: f64,
    /// The full-size disc's thickness (mm) for --tensile-mpa.
    #[arg(long, default_value_t = 25.0)]
    disc_thickness_mm: f64,
    /// The disc's platens for --tensile-mpa. Curved jaws with bond-equivalent springs
    /// by default: with flat Hertz platens the disc crushed under them (docs/lab.md).
    #[arg(long, value_enum, default_value = "curved")]
    disc_jaws: JawsArg,
    /// The disc's plate springs for --tensile-mpa.
    #[arg(long, value_enum, default_value = "bond-equivalent")]
    disc_plate_springs: PlateSpringsArg,
    /// The disc's loading rate (mm/ms) for --tensile-mpa [default: the cylinder's, at
    /// most 0.05: at 0.1 mm/ms the calibrated disc's plates were 17.9 % apart (rms)].
    #[arg(long)]
    disc_rate_mm_per_ms: Option<f64>,
    /// Multiply the starting bond modulus, strengths and particle modulus by this (to
    /// start deliberately off).
    #[arg(long, default_value_t = 1.0)]
    start_scale: f64,
    /// Starting k̄s/k̄n (default: the preset's).
    #[arg(long)]
    start_stiffness_ratio: Option<f64>,
    /// Small calibration specimen height (mm).
    #[arg(long, default_value_t = 40.0)]
    small_height_mm: f64,
    /// Small calibration specimen radius (mm).
    #[arg(long, default_value_t = 12.5)]
    small_radius_mm: f64,
    /// Largest number of small-specimen trials per pass.
    #[arg(long, default_value_t = 6)]
    max_trials: usize,
    /// Largest number of passes (each ends with a full-size run).
    #[arg(long, default_value_t = 3)]
    max_passes: usize,
    /// Output folder (trials.jsonl, report.json); a calibration continues there.
    #[arg(long, default_value = "out/calibrate")]
    out: PathBuf,
}

/// The Brazilian test of a calibration with a tensile target: the cylinder's test
/// on the disc `--disc-*` give, at the cylinder's rate capped at the Brazilian
/// command's unless `--disc-rate-mm-per-ms` gives one.
fn calibration_disc(a: &CalibrateArgs, t: &CylinderTest) -> CylinderTest {
    let mut d = t
        .clone()
        .brazilian(a.disc_diameter_mm * 1e-3, a.disc_thickness_mm * 1e-3);
    d.loading_rate_m_s = match a.disc_rate_mm_per_ms {
        Some(v) => v,
        None => d.loading_rate_m_s.min(BRAZILIAN_RATE_M_S),
    };
    d.jaws = a.disc_jaws.jaws();
    a.disc_plate_springs.apply(&mut d);
    d
}

fn run_calibrate(a: &CalibrateArgs) -> crate::Result<()> {
    use crate::lab::calibrate::{Calibration, Targets, Tolerances, calibrate_with};
    let mut t = a.preset.test()?;
    t.bond.modulus_pa *= a.start_scale;
    t.particle.young_modulus_pa *= a.start_scale;
    t.bond.tensile_strength_pa *= a.start_scale;
    t.bond.shear_strength_pa *= a.start_scale;
    if let Some(r) = a.start_stiffness_ratio {
        t.bond.stiffness_ratio = r;
    }
    t.validate()?;
    let tensile_test = a.tensile_mpa.map(|_| calibration_disc(a, &t));
    let c = Calibration {
        test: t,
        targets: Targets {
            strength_pa: a.strength_mpa.map(|v| v * 1e6),
            young_modulus_pa: a.young_gpa.map(|v| v * 1e9),
            poisson_ratio: a.poisson,
            strain_at_peak: a.strain_at_peak,
            tensile_strength_pa: a.tensile_mpa.map(|v| v * 1e6),
        },
        tolerances: Tolerances::default(),
        tensile_test,
        calibration_height_m: a.small_height_mm * 1e-3,
        calibration_radius_m: a.small_radius_mm * 1e-3,
        max_trials_per_pass: a.max_trials,
        max_passes: a.max_passes,
    };
    // Every input checked before the folder is touched or a trial starts (the
    // option for each field: --strength-mpa, --young-gpa, --poisson, --strain-at-peak,
    // --small-height-mm, --small-radius-mm, --max-trials, --max-passes).
    let problems = c.validate();
    if !problems.is_empty() {
        return Err(crate::DembondError::Invalid(problems));
    }
    let stop = crate::cli::interrupt::install();
    // A calibration continues its own trial log in --out: the folder is locked, not
    // refused for holding one (calibrate refuses a log of other targets).
    let _folder = RunFolder::claim(&a.out, "--out", true, false)?;
    if Manifest::read(&a.out)?.is_none() {
        Manifest::new("calibrate", &c, Vec::new())?.write(&a.out)?;
    }
    // Under mpirun, rank 0 hands each test to the other ranks and runs it split.
    let mut run_test = |t: &CylinderTest, stop: &crate::lab::StopFlag| {
        #[cfg(feature = "mpi")]
        if split::leading() {
            let led = split::lead(t, None, |comm, opts| {
                let s = cylinder::make_specimen(t);
                // Every rank says it is ready, as the followers' `run_split_quietly`.
                let unready = crate::dist::first_unready(comm, s.is_ok());
                let s = s?;
                if let Some(r) = unready {
                    return Err(crate::DembondError::Other(format!(
                        "rank {r} could not make its specimen"
                    )));
                }
                let out = cylinder::run_split(t, Some(&s), comm, opts, &mut stop.clone())?;
                Ok(out.summary)
            });
            return led.expect("this process leads");
        }
        crate::lab::calibrate::run_test_here(t, stop)
    };
    let rep = calibrate_with(
        &c,
        &a.out,
        &mut |tr| {
            eprintln!(
                "trial {:2} ({}, pass {}): G_b {:.1} GPa, E_p {:.1} GPa, ks/kn {:.3}, σc {:.3} GPa, τc {:.3} GPa → {:.2} MPa, E {:.2} GPa, ν {:.3}, ε_peak {:.5}{} ({:.0} s)",
                tr.index,
                tr.specimen,
                tr.pass,
                tr.knobs.modulus_pa / 1e9,
                tr.knobs.particle_modulus_pa / 1e9,
                tr.knobs.stiffness_ratio,
                tr.knobs.tensile_strength_pa / 1e9,
                tr.knobs.shear_strength_pa / 1e9,
                tr.measured.strength_pa / 1e6,
                tr.measured.young_modulus_pa / 1e9,
                tr.measured.poisson_ratio,
                tr.measured.strain_at_peak,
                trial_note(&tr.measured),
                tr.wall_s
            );
        },
        &stop,
        &mut run_test,
    )?;
    println!(
        "{} trials in {:.0} s; verification: {:.2} MPa, E {:.2} GPa, ν {:.3}, ε_peak {:.5}{}; {}\n{}",
        rep.trials.len(),
        rep.wall_s,
        rep.verification.strength_pa / 1e6,
        rep.verification.young_modulus_pa / 1e9,
        rep.verification.poisson_ratio,
        rep.verification.strain_at_peak,
        trial_note(&rep.verification),
        if rep.converged {
            "within tolerance"
        } else {
            "NOT within tolerance"
        },
        rep.scene_snippet
    );
    Ok(())
}

#[derive(clap::Args)]
struct RunArgs {
    /// The scene file.
    scene: PathBuf,
    /// Output folder.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Field overrides, `path=value` (e.g. `stop.steps=100`).
    #[arg(long = "set", value_name = "PATH=VALUE")]
    overrides: Vec<String>,
    /// Only load and check the scene.
    #[arg(long)]
    check: bool,
    /// Replace the results of a previous run in --out.
    #[arg(long)]
    overwrite: bool,
    /// Physics checks to turn off, added to the scene's `checks.allow`
    /// (docs/reliability.md).
    #[arg(long, value_enum, value_delimiter = ',')]
    allow: Vec<AllowArg>,
    #[command(flatten)]
    decomposition: DecompositionArgs,
}

/// How a run is split over the ranks of `mpirun` (refused without it).
#[derive(clap::Args, Clone, Copy, Debug, Default)]
struct DecompositionArgs {
    /// Under mpirun: how the space is cut between the ranks, slabs across the loading
    /// axis or recursive bisection into boxes (docs/scaling.md); the results are the
    /// same bits either way.
    #[arg(long, value_enum)]
    decomposition: Option<crate::dist::Layout>,
    /// Under mpirun: the decomposition skin s_d (mm): how far a particle drifts before
    /// the particles are redistributed, and how far beyond the pair reach ghosts are
    /// kept (default: the larger of twice the Verlet skin and 0.8 times the largest
    /// radius; docs/scaling.md). The same bits at any value.
    #[arg(long, value_name = "MM")]
    decomposition_skin_mm: Option<f64>,
}

/// Says how a run is split over `ranks` ranks.
fn say_split(ranks: usize, opts: &crate::dist::DistOptions) {
    let how = match opts.layout {
        crate::dist::Layout::Slabs => "slabs along z",
        crate::dist::Layout::Bisection => "boxes by recursive bisection",
    };
    eprintln!("split over {ranks} ranks ({how})");
}

/// What a scene's world is, in a line: particles, bonds, time step and critical step.
fn world_line(w: &crate::engine::world::World) -> String {
    format!(
        "{} particles, {} bonds, dt {:.3e} s (critical {:.3e} s)",
        w.len(),
        w.bonds().len(),
        w.dt(),
        w.critical().critical_s
    )
}

/// A scene's world built, the particles its outputs name resolved, its output folder
/// claimed (the guard holds the lock) and its manifest written: the world first, so a
/// scene that cannot be built touches no folder.
fn prepare_scene(
    a: &RunArgs,
    mut scene: crate::scene::Scene,
    base: &std::path::Path,
) -> crate::Result<(
    crate::scene::Scene,
    crate::engine::world::World,
    Option<RunFolder>,
)> {
    let (world, recorded) = crate::scene::build_world_and_outputs(&scene, base)?;
    scene.outputs.particles = recorded;
    scene.outputs.groups.clear();
    let folder = match &a.out {
        Some(d) => {
            let f = RunFolder::claim(d, "--out", false, a.overwrite)?;
            let mut inputs = vec![manifest::InputFile::of(&a.scene)?];
            for src in &scene.particles {
                if let crate::scene::schema::ParticleSource::PackingFile(p) = src {
                    inputs.push(manifest::InputFile::of(&base.join(&p.path))?);
                }
            }
            Manifest::new("run", &scene, inputs)?.write(d)?;
            Some(f)
        }
        None => None,
    };
    eprintln!("{}: {}", a.scene.display(), world_line(&world));
    Ok((scene, world, folder))
}

/// Runs a scene: on this process or, under mpirun, handed by rank 0 to the other ranks
/// and split over them all. Rank 0 hands the scene out, builds the world alone and
/// hands each rank its part ([`crate::scene::run::run_world_split`]): no other rank
/// builds or holds the whole world.
fn run_scene_world(
    a: &RunArgs,
    scene: crate::scene::Scene,
    base: &std::path::Path,
    hooks: crate::scene::RunHooks<'_>,
) -> crate::Result<crate::scene::SceneRun> {
    #[cfg(feature = "mpi")]
    if split::leading() {
        let led = split::lead_scene(&scene, |comm, opts| {
            let (scene, world, _folder) = match prepare_scene(a, scene.clone(), base) {
                Ok(p) => p,
                Err(e) => {
                    // The others, building theirs, learn it where the run starts.
                    crate::dist::first_unready(comm, false);
                    return Err(e);
                }
            };
            say_split(crate::dist::Comm::size(comm), &opts);
            crate::scene::run::run_world_split(
                &scene,
                Some(world),
                comm,
                opts,
                a.out.as_deref(),
                hooks,
            )
        });
        return led.expect("this process leads");
    }
    let (scene, world, _folder) = prepare_scene(a, scene, base)?;
    crate::scene::run_world_with(&scene, world, a.out.as_deref(), hooks)
}

fn run_scene(a: &RunArgs) -> crate::Result<()> {
    refuse_decomposition(&a.decomposition)?;
    let mut ov = Vec::new();
    for o in &a.overrides {
        let Some((k, v)) = o.split_once('=') else {
            return Err(crate::DembondError::Invalid(vec![crate::Problem::new(
                "--set",
                o,
                "expected PATH=VALUE",
            )]));
        };
        ov.push((k.to_string(), v.to_string()));
    }
    let stop = crate::cli::interrupt::install();
    let mut scene = crate::scene::apply_overrides(crate::scene::load_scene(&a.scene)?, &ov)?;
    add_allowed(&mut scene.checks.allow, &a.allow);
    let base = a.scene.parent().unwrap_or(std::path::Path::new("."));
    if a.check {
        let w = crate::scene::build_world(&scene, base)?;
        println!("{}: ok, {}", a.scene.display(), world_line(&w));
        return Ok(());
    }
    let mut progress = |p: &crate::scene::Progress| {
        let done = p
            .fraction
            .map_or(String::new(), |f| format!(" ({:.1} %)", 100.0 * f));
        eprintln!(
            "t {:.4e} s, step {}{done}, kinetic energy {:.3e} J, {:.3e} particle-steps/s",
            p.time_s, p.step, p.kinetic_energy_j, p.particle_steps_per_s
        );
    };
    let hooks = crate::scene::RunHooks {
        progress: Some(&mut progress),
        stop: Some(&stop),
    };
    let run = run_scene_world(a, scene, base, hooks)?;
    for w in &run.report.warnings {
        eprintln!("warning: {w}");
    }
    println!(
        "{}",
        serde_json::to_string_pretty(&run.report).unwrap_or_default()
    );
    if run.report.stop_reason == "interrupted" {
        return Err(crate::DembondError::Interrupted(format!(
            "{} stopped at step {}{}",
            a.scene.display(),
            run.report.steps,
            a.out
                .as_ref()
                .map_or(String::new(), |d| format!(", outputs in {}", d.display()))
        )));
    }
    Ok(())
}

/// The cylinder's size, where a command takes it.
#[derive(clap::Args, Clone, Copy)]
struct CylinderSize {
    /// Specimen height (mm).
    #[arg(long)]
    height_mm: Option<f64>,
    /// Specimen radius (mm).
    #[arg(long)]
    specimen_radius_mm: Option<f64>,
}

impl CylinderSize {
    fn shape(self) -> Shape {
        Shape::Cylinder {
            height_mm: self.height_mm,
            radius_mm: self.specimen_radius_mm,
        }
    }
}

#[derive(clap::Args)]
struct CylinderArgs {
    #[command(flatten)]
    specimen: CylinderSize,
    /// Output folder [default: out/cylinder].
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    test: TestArgs,
}

#[derive(clap::Args)]
struct BrazilianArgs {
    /// Disc diameter D (mm) [default: 50; 25 with --preset quick]. The loading rate is
    /// the preset's but at most 0.05 mm/ms unless --rate-mm-per-ms is given.
    #[arg(long)]
    diameter_mm: Option<f64>,
    /// Disc thickness t (mm) [default: 25; 12.5 with --preset quick].
    #[arg(long)]
    thickness_mm: Option<f64>,
    /// Loading platens: flat, or ISRM's curved jaws (radius 1.5 × the disc's)
    /// [default: flat].
    #[arg(long, value_enum)]
    jaws: Option<JawsArg>,
    /// Output folder [default: out/brazilian].
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    test: TestArgs,
}

#[derive(clap::Args)]
struct TriaxialArgs {
    /// Confining pressures (MPa), e.g. `0,5,10,20`: one run each (in --out/p-P-MPa
    /// when more than one), then the Mohr–Coulomb and Richart envelopes fitted to the
    /// peaks in --out/triaxial_summary.json.
    #[arg(long, value_delimiter = ',', num_args = 1.., required = true)]
    confining_mpa: Vec<f64>,
    #[command(flatten)]
    specimen: CylinderSize,
    /// Output folder [default: out/triaxial].
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    test: TestArgs,
}

#[derive(clap::Args)]
struct SweepArgs {
    /// The parameter varied.
    #[arg(long, value_enum)]
    parameter: SweepParameterArg,
    /// Its values (λ, or MAXGAP in mm), e.g. `0.6,0.8,1.0`: one cylinder run each, in
    /// --out/PARAMETER-VALUE.
    #[arg(long, value_delimiter = ',', num_args = 1.., required = true)]
    values: Vec<f64>,
    #[command(flatten)]
    specimen: CylinderSize,
    /// Output folder [default: out/sweep]: sweep.csv and the plots.
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    test: TestArgs,
}

/// `--parameter`.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum SweepParameterArg {
    /// The bond radius multiplier λ (SFA).
    RadiusMultiplier,
    /// The bonding gap MAXGAP (mm).
    MaxGapMm,
}

/// The Brazilian test's loading rate unless `--rate-mm-per-ms` gives one: the
/// preset's, at most this (m/s).
const BRAZILIAN_RATE_M_S: f64 = 0.05;

/// `--jaws`.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum JawsArg {
    /// Flat steel platens.
    Flat,
    /// ISRM's curved jaws.
    Curved,
}

impl JawsArg {
    /// The test's jaws.
    fn jaws(self) -> cylinder::Jaws {
        match self {
            JawsArg::Flat => cylinder::Jaws::Flat,
            JawsArg::Curved => cylinder::Jaws::Curved,
        }
    }
}

/// The specimen of a lab command, as its options give it.
#[derive(Clone, Copy)]
enum Shape {
    /// `cylinder`: height and radius (mm), when given.
    Cylinder {
        height_mm: Option<f64>,
        radius_mm: Option<f64>,
    },
    /// `brazilian`: diameter and thickness (mm) and jaws, when given.
    Disc {
        diameter_mm: Option<f64>,
        thickness_mm: Option<f64>,
        jaws: Option<JawsArg>,
    },
    /// `triaxial`: height and radius (mm) when given, and the confining pressure (Pa).
    Triaxial {
        height_mm: Option<f64>,
        radius_mm: Option<f64>,
        confining_pa: f64,
    },
}

/// A `cylinder`, `brazilian` or `triaxial` command (or one run of a series): its name,
/// options, output folder and specimen.
#[derive(Clone)]
struct LabCommand<'a> {
    name: &'static str,
    a: &'a TestArgs,
    out: PathBuf,
    shape: Shape,
}

impl LabCommand<'_> {
    fn cylinder(c: &CylinderArgs) -> LabCommand<'_> {
        LabCommand {
            name: "cylinder",
            a: &c.test,
            out: c.out.clone().unwrap_or_else(|| "out/cylinder".into()),
            shape: c.specimen.shape(),
        }
    }

    fn triaxial(c: &TriaxialArgs, confining_mpa: f64, out: PathBuf) -> LabCommand<'_> {
        LabCommand {
            name: "triaxial",
            a: &c.test,
            out,
            shape: Shape::Triaxial {
                height_mm: c.specimen.height_mm,
                radius_mm: c.specimen.specimen_radius_mm,
                confining_pa: confining_mpa * 1e6,
            },
        }
    }

    fn brazilian(c: &BrazilianArgs) -> LabCommand<'_> {
        LabCommand {
            name: "brazilian",
            a: &c.test,
            out: c.out.clone().unwrap_or_else(|| "out/brazilian".into()),
            shape: Shape::Disc {
                diameter_mm: c.diameter_mm,
                thickness_mm: c.thickness_mm,
                jaws: c.jaws,
            },
        }
    }
}

/// The options `cylinder`, `brazilian` and `triaxial` share.
#[derive(clap::Args)]
struct TestArgs {
    #[command(flatten)]
    preset: PresetArgs,
    /// Poly-disperse particles: a size distribution in RON, SI units, as `dembond pack
    /// --distribution` takes it, e.g. a sieve curve `Grading(points: [(diameter_m:
    /// 1.5e-3, passing: 0), (diameter_m: 3e-3, passing: 1)], basis: Volume)`; the
    /// nominal radius (skin, plate springs, membrane cells) is then the mean of its
    /// smallest and largest unless --radius-mm gives it.
    #[arg(long)]
    distribution: Option<String>,
    /// Packing solid fraction (default: the thesis's for the radius).
    #[arg(long)]
    density: Option<f64>,
    #[command(flatten)]
    decomposition: DecompositionArgs,
    /// Compact the packing isotropically at this stress (MPa) before the bonds form:
    /// membrane and frictionless servoed plates, the test's contact law, until at rest
    /// (docs/lab.md, "Coordination along the axis").
    #[arg(long)]
    compaction_mpa: Option<f64>,
    /// Packing seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Several specimens: run the test once per seed (e.g. `--seeds 1,2,3`), each in
    /// `--out`/seed-S, and write the mean and standard deviation of the results to
    /// `--out`/seeds_summary.json.
    #[arg(long, value_delimiter = ',', num_args = 1.., conflicts_with_all = ["seed", "resume"])]
    seeds: Vec<u64>,
    /// Fraction of the critical time step.
    #[arg(long)]
    safety: Option<f64>,
    /// Density (mass) scaling factor.
    #[arg(long)]
    density_scale: Option<f64>,
    /// Stop at this axial strain.
    #[arg(long)]
    max_strain: Option<f64>,
    /// Stop once the stress has fallen below this fraction of the peak (default 0.7).
    #[arg(long)]
    stop_below_peak: Option<f64>,
    /// Particle–plate friction coefficient (default 0.3, as the thesis; 0 for
    /// lubricated plates).
    #[arg(long)]
    plate_friction: Option<f64>,
    /// Particle–plate springs: hertz (with steel, the presets') or bond-equivalent
    /// (linear, as stiff as one bond).
    #[arg(long, value_enum)]
    plate_springs: Option<PlateSpringsArg>,
    /// Bond gap MAXGAP (mm): particle pairs closer than this at the start are bonded
    /// (default 0.01, the thesis's Table 13).
    #[arg(long)]
    bond_gap_mm: Option<f64>,
    /// Capped ends: bonds within this distance (mm) of either plate get
    /// `--end-cap-strength` times the strength (default: no caps, as the thesis).
    #[arg(long)]
    end_caps_mm: Option<f64>,
    /// Strength factor of the bonds in the end caps (with `--end-caps-mm`; default 2).
    #[arg(long, requires = "end_caps_mm")]
    end_cap_strength: Option<f64>,
    /// Bond coordination uniform along the axis: each tenth of the height short of the
    /// best-bonded tenth gets bonds between its closest unbonded neighbours until it is
    /// within 0.02 of it (default: the MAXGAP rule alone, as the thesis).
    #[arg(long)]
    equalize_coordination: bool,
    /// VTK frames over the run.
    #[arg(long)]
    vtk_frames: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Continue the run in --out from its latest checkpoint. The checkpoint must be the
    /// folder's run (manifest.json) and other options must not change its test.
    #[arg(long)]
    resume: bool,
    /// With --resume: continue even if the checkpoint is not the folder's run or options
    /// differ (the checkpoint's options are used; the mismatch is recorded in
    /// manifest.json).
    #[arg(long, requires = "resume")]
    accept_mismatch: bool,
    /// Replace the results of a previous run in --out (without it, a folder holding a
    /// checkpoint or a summary is refused).
    #[arg(long)]
    overwrite: bool,
    /// Checkpoint every N steps (0 = not by steps).
    #[arg(long)]
    checkpoint_every_steps: Option<u64>,
    /// Checkpoint every M minutes of wall time, at the next record (0 = not by time;
    /// default 10).
    #[arg(long)]
    checkpoint_every_minutes: Option<f64>,
}

/// `--plate-springs`.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum PlateSpringsArg {
    /// Hertz with the plate's material (steel).
    Hertz,
    /// Linear, as stiff as one bond.
    BondEquivalent,
}

impl PlateSpringsArg {
    /// Gives `t` these plate springs.
    fn apply(self, t: &mut CylinderTest) {
        t.plate_springs = match self {
            PlateSpringsArg::Hertz => {
                t.plate_contact.stiffness = crate::engine::contact::PlateStiffness::Law;
                cylinder::PlateSprings::AsGiven
            }
            PlateSpringsArg::BondEquivalent => cylinder::PlateSprings::BondEquivalent,
        };
    }
}

fn cylinder_test(c: &LabCommand) -> crate::Result<CylinderTest> {
    let mut t = c.a.preset.test()?;
    apply_cylinder_args(c, &mut t)?;
    t.validate()?;
    Ok(t)
}

/// Applies the options given (other than those of [`PresetArgs`]) to `t`; a
/// `brazilian` command turns a uniaxial test into a Brazilian one on the default disc
/// (50 × 25 mm, or 25 × 12.5 mm for the quick preset) where its size is not given.
fn apply_cylinder_args(c: &LabCommand, t: &mut CylinderTest) -> crate::Result<()> {
    let a = c.a;
    if let Some(src) = &a.distribution {
        let d: crate::pack::SizeDistribution = ron::from_str(src).map_err(|e| {
            crate::DembondError::Invalid(vec![crate::Problem::new(
                "--distribution",
                src,
                &format!("not a size distribution in RON: {e}"),
            )])
        })?;
        if a.preset.radius_mm.is_none() {
            t.particle_radius_m = 0.5 * (d.min_radius_m() + d.max_radius_m());
        }
        t.sizes = Some(d);
    }
    match c.shape {
        Shape::Triaxial {
            height_mm,
            radius_mm,
            confining_pa,
        } => {
            t.loading = cylinder::Loading::Triaxial;
            t.confining_pa = confining_pa;
            if let Some(h) = height_mm {
                t.specimen_height_m = h * 1e-3;
            }
            if let Some(r) = radius_mm {
                t.specimen_radius_m = r * 1e-3;
            }
        }
        Shape::Cylinder {
            height_mm,
            radius_mm,
        } => {
            if let Some(h) = height_mm {
                t.specimen_height_m = h * 1e-3;
            }
            if let Some(r) = radius_mm {
                t.specimen_radius_m = r * 1e-3;
            }
        }
        Shape::Disc {
            diameter_mm,
            thickness_mm,
            jaws,
        } => {
            if t.loading != cylinder::Loading::Brazilian {
                let scale = if t.preset == "quick" { 0.5 } else { 1.0 };
                *t = t.clone().brazilian(50e-3 * scale, 25e-3 * scale);
                // The disc peaks at a few hundredths of a millimetre: at the default
                // preset's 0.3 mm/ms its plates' forces differed by 16 % rms (not
                // quasi-static), at 0.05 mm/ms by 4 % (docs/lab.md).
                if a.preset.rate_mm_per_ms.is_none() {
                    t.loading_rate_m_s = t.loading_rate_m_s.min(BRAZILIAN_RATE_M_S);
                }
            }
            if let Some(d) = diameter_mm {
                t.specimen_radius_m = 0.5 * d * 1e-3;
            }
            if let Some(h) = thickness_mm {
                t.specimen_height_m = h * 1e-3;
            }
            if let Some(j) = jaws {
                t.jaws = j.jaws();
            }
        }
    }
    if a.density.is_some() {
        t.packing_density = a.density;
    }
    if let Some(s) = a.seed {
        t.seed = s;
    }
    if let Some(s) = a.safety {
        t.time_step_safety = s;
    }
    if let Some(s) = a.density_scale {
        t.density_scale = s;
    }
    if let Some(s) = a.max_strain {
        t.max_strain = s;
    }
    if let Some(f) = a.stop_below_peak {
        t.stop_below_peak = f;
    }
    if let Some(f) = a.plate_friction {
        t.plate_contact.friction = f;
    }
    if let Some(p) = a.plate_springs {
        p.apply(t);
    }
    if let Some(p) = a.compaction_mpa {
        t.compaction = Some(cylinder::Compaction {
            pressure_pa: p * 1e6,
        });
    }
    if let Some(g) = a.bond_gap_mm {
        t.bond.max_gap_m = g * 1e-3;
    }
    if a.equalize_coordination {
        t.equalize_coordination = true;
    }
    if let Some(mm) = a.end_caps_mm {
        t.end_caps = Some(crate::lab::cylinder::EndCaps {
            thickness_m: mm * 1e-3,
            strength_factor: a.end_cap_strength.unwrap_or(2.0),
        });
    }
    if let Some(f) = a.vtk_frames {
        t.vtk_frames = f;
    }
    if let Some(n) = a.checkpoint_every_steps {
        t.checkpoint_every_steps = n;
    }
    if let Some(m) = a.checkpoint_every_minutes {
        t.checkpoint_every_minutes = m;
    }
    Ok(())
}

/// The checkpoint a resume continues from: read whole (one process), or only its
/// driver state and time (split over ranks: each rank reads its share when the run
/// starts, `dist::load_split_with`).
enum Resumed {
    Whole(
        Box<(
            crate::engine::world::World,
            crate::lab::cylinder_checkpoint::SavedRun,
        )>,
    ),
    Split(Box<crate::lab::cylinder_checkpoint::SavedRun>, f64),
}

impl Resumed {
    fn saved(&self) -> &crate::lab::cylinder_checkpoint::SavedRun {
        match self {
            Resumed::Whole(w) => &w.1,
            Resumed::Split(s, _) => s,
        }
    }
}

/// `--resume`: the checkpoint must be the folder's run, and options given with it must
/// not change its test ([`manifest::check_resume`]).
/// Returns the checkpoint, read once (under mpirun, its driver state only).
fn check_cylinder_resume(c: &LabCommand) -> crate::Result<Resumed> {
    let a = c.a;
    #[cfg(feature = "mpi")]
    let leading = split::leading();
    #[cfg(not(feature = "mpi"))]
    let leading = false;
    let (resumed, step) = if leading {
        let (saved, step, time_s) = crate::lab::cylinder_checkpoint::read_saved(&c.out)?;
        (Resumed::Split(Box::new(saved), time_s), step)
    } else {
        let (w, saved) = crate::lab::cylinder_checkpoint::load(&c.out)?;
        let step = w.state().step;
        (Resumed::Whole(Box::new((w, saved))), step)
    };
    let ck = &resumed.saved().progress.test;
    let mut given = ck.clone();
    if let Some(p) = &a.preset.preset {
        given.preset = p.clone();
    }
    a.preset.apply(&mut given);
    apply_cylinder_args(c, &mut given)?;
    manifest::check_resume(&c.out, c.name, ck, &given, step, a.accept_mismatch)?;
    Ok(resumed)
}

fn run_cylinder(c: &LabCommand) -> crate::Result<()> {
    let a = c.a;
    crate::cli::interrupt::install();
    no_decomposition(a)?;
    if !a.seeds.is_empty() {
        return run_cylinder_seeds(c);
    }
    // Options are checked before the folder is claimed, the folder before any work.
    let t = if a.resume {
        None
    } else {
        Some(cylinder_test(c)?)
    };
    let _folder = RunFolder::claim(&c.out, "--out", a.resume, a.overwrite)?;
    let (t, checkpoint) = match t {
        Some(t) => {
            Manifest::new(c.name, &t, Vec::new())?.write(&c.out)?;
            (t, None)
        }
        None => {
            let loaded = check_cylinder_resume(c)?;
            (loaded.saved().progress.test.clone(), Some(loaded))
        }
    };
    let out = run_one_cylinder(&t, &c.out, a.quiet, checkpoint)?;
    if out.summary.stop_reason == "interrupted" {
        return Err(interrupted_cylinder(&out, c));
    }
    Ok(())
}

/// Refuses a list option (`option`) that gives a value twice, saying `why` it matters.
fn given_once<T: PartialEq + std::fmt::Display + std::fmt::Debug>(
    option: &str,
    values: &[T],
    why: &str,
) -> crate::Result<()> {
    for (k, v) in values.iter().enumerate() {
        if values[..k].contains(v) {
            return Err(crate::DembondError::Invalid(vec![crate::Problem::new(
                option,
                format!("{values:?}"),
                &format!("{v} is given twice: {why}"),
            )]));
        }
    }
    Ok(())
}

/// `--decomposition` without `mpirun` is refused: it would change nothing.
fn no_decomposition(a: &TestArgs) -> crate::Result<()> {
    refuse_decomposition(&a.decomposition)
}

/// [`no_decomposition`] of the values given: each one given is refused.
fn refuse_decomposition(d: &DecompositionArgs) -> crate::Result<()> {
    #[cfg(feature = "mpi")]
    if split::leading() {
        return Ok(());
    }
    let why = "cuts a run split over ranks: start the command with `mpirun -np N` on a build with --features mpi";
    let mut problems = Vec::new();
    if let Some(l) = d.decomposition {
        problems.push(crate::Problem::new(
            "--decomposition",
            format!("{l:?}").to_lowercase(),
            why,
        ));
    }
    if let Some(mm) = d.decomposition_skin_mm {
        problems.push(crate::Problem::new(
            "--decomposition-skin-mm",
            mm.to_string(),
            why,
        ));
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(crate::DembondError::Invalid(problems))
    }
}

/// `triaxial`: one run per confining pressure; with more than one, each in
/// OUT/p-P-MPa and the envelopes fitted in OUT/triaxial_summary.json.
fn run_triaxial(a: &TriaxialArgs) -> crate::Result<()> {
    no_decomposition(&a.test)?;
    use crate::lab::cylinder::{TriaxialPoint, fit_envelope};
    let root = a.out.clone().unwrap_or_else(|| "out/triaxial".into());
    let mut bad = Vec::new();
    for &p in &a.confining_mpa {
        crate::check_non_negative(&mut bad, "--confining-mpa", p);
    }
    if !bad.is_empty() {
        return Err(crate::DembondError::Invalid(bad));
    }
    given_once(
        "--confining-mpa",
        &a.confining_mpa,
        "each pressure's run would be repeated",
    )?;
    if a.confining_mpa.len() == 1 {
        return run_cylinder(&LabCommand::triaxial(a, a.confining_mpa[0], root));
    }
    if a.test.resume || !a.test.seeds.is_empty() {
        return Err(crate::DembondError::Invalid(vec![crate::Problem::new(
            "--confining-mpa",
            format!("{:?}", a.confining_mpa),
            "a series of pressures takes neither --resume nor --seeds: resume or repeat one run with a single --confining-mpa and its --out (OUT/p-P-MPa)",
        )]));
    }
    crate::cli::interrupt::install();
    // Every pressure's test is checked before anything runs.
    let runs: Vec<LabCommand> = a
        .confining_mpa
        .iter()
        .map(|&p| LabCommand::triaxial(a, p, root.join(format!("p-{p}-MPa"))))
        .collect();
    for c in &runs {
        cylinder_test(c)?;
    }
    let _root = RunFolder::claim(&root, "--out", false, a.test.overwrite)?;
    let mut points = Vec::new();
    for c in &runs {
        let t = cylinder_test(c)?;
        let out = run_in_own_folder(c.name, &t, &c.out, &a.test)?;
        if out.summary.stop_reason == "interrupted" {
            return Err(interrupted_cylinder(&out, c));
        }
        points.push(TriaxialPoint::of(&out.summary));
    }
    let env = fit_envelope(&points);
    let path = root.join("triaxial_summary.json");
    let json = serde_json::to_string_pretty(&env)
        .map_err(|e| crate::DembondError::Other(format!("triaxial_summary.json: {e}")))?;
    crate::atomic::write_atomic(&path, json.as_bytes())
        .map_err(|e| crate::DembondError::Other(format!("{}: {e}", path.display())))?;
    println!("σ3 (MPa)  q peak (MPa)  σ1 (MPa)  axial strain at peak");
    for p in &env.points {
        println!(
            "{:8.2}  {:12.2}  {:8.2}  {:.5}",
            p.sigma3_pa / 1e6,
            p.deviator_peak_pa / 1e6,
            p.sigma1_pa / 1e6,
            p.strain_at_peak
        );
    }
    println!(
        "Richart: σ1 = {:.2} MPa + {:.3} σ3; Mohr–Coulomb: cohesion {:.2} MPa, friction angle {:.1}° (fit rms {:.2} MPa)\nsummary in {}",
        env.richart_fc_pa / 1e6,
        env.richart_k,
        env.cohesion_pa / 1e6,
        env.friction_angle_deg,
        env.rms_residual_pa / 1e6,
        path.display()
    );
    Ok(())
}

/// `sweep`: the cylinder at each value, in OUT/PARAMETER-VALUE, then OUT/sweep.csv
/// and its plots.
fn run_sweep(a: &SweepArgs) -> crate::Result<()> {
    use crate::lab::sweep::{SweepParameter, SweepRow, write_sweep};
    no_decomposition(&a.test)?;
    let param = match a.parameter {
        SweepParameterArg::RadiusMultiplier => SweepParameter::RadiusMultiplier,
        SweepParameterArg::MaxGapMm => SweepParameter::MaxGapMm,
    };
    let root = a.out.clone().unwrap_or_else(|| "out/sweep".into());
    if a.test.resume || !a.test.seeds.is_empty() {
        return Err(crate::DembondError::Invalid(vec![crate::Problem::new(
            "--values",
            format!("{:?}", a.values),
            "a sweep takes neither --resume nor --seeds: resume or repeat one value with `dembond cylinder` and its --out (OUT/PARAMETER-VALUE)",
        )]));
    }
    given_once("--values", &a.values, "each value's run would be repeated")?;
    crate::cli::interrupt::install();
    let base = LabCommand {
        name: "cylinder",
        a: &a.test,
        out: root.clone(),
        shape: a.specimen.shape(),
    };
    let base_test = cylinder_test(&base)?;
    // Every value's test is checked before anything runs.
    let tests: Vec<CylinderTest> = a
        .values
        .iter()
        .map(|&v| param.apply(&base_test, v))
        .collect();
    for t in &tests {
        t.validate()?;
    }
    let _root = RunFolder::claim(&root, "--out", false, a.test.overwrite)?;
    let mut rows = Vec::new();
    for (t, &v) in tests.iter().zip(&a.values) {
        let dir = root.join(format!("{}-{v}", param.name()));
        let c = LabCommand {
            out: dir.clone(),
            ..base.clone()
        };
        let out = run_in_own_folder("cylinder", t, &dir, &a.test)?;
        if out.summary.stop_reason == "interrupted" {
            write_sweep(&root, param, &rows)?;
            return Err(interrupted_cylinder(&out, &c));
        }
        rows.push(SweepRow::of(v, &out.summary));
        // The table is rewritten after every value, so an interrupted sweep keeps it.
        write_sweep(&root, param, &rows)?;
    }
    println!(
        "{:>10}  peak (MPa)  strain at peak  E (GPa)  ν gauge  bonds/particle  wall (s)",
        param.name()
    );
    for r in &rows {
        println!(
            "{:>10}  {:10.2}  {:14.5}  {:7.2}  {:7.3}  {:14.2}  {:8.1}",
            r.value,
            r.peak_stress_pa / 1e6,
            r.strain_at_peak,
            r.young_modulus_pa / 1e9,
            r.poisson_ratio,
            r.mean_bond_coordination,
            r.wall_s
        );
    }
    println!("table and plots in {}", root.display());
    Ok(())
}

/// One run of a series (seeds, pressures, sweep values) in its own folder `dir`: the
/// folder claimed (held for the run), its manifest written as command `name`, the
/// test run with its outputs and progress.
fn run_in_own_folder(
    name: &str,
    t: &CylinderTest,
    dir: &std::path::Path,
    a: &TestArgs,
) -> crate::Result<cylinder::Outcome> {
    let _folder = RunFolder::claim(dir, "--out", false, a.overwrite)?;
    Manifest::new(name, t, Vec::new())?.write(dir)?;
    run_one_cylinder(t, dir, a.quiet, None)
}

/// `--seeds`: one run per seed in OUT/seed-S, then the statistics in
/// OUT/seeds_summary.json. An interrupt ends the series with the seeds done so far.
fn run_cylinder_seeds(c: &LabCommand) -> crate::Result<()> {
    use crate::lab::cylinder::SeedStatistics;
    let a = c.a;
    given_once(
        "--seeds",
        &a.seeds,
        "the same seed gives the same specimen, and would count twice in the statistics",
    )?;
    let base = cylinder_test(c)?;
    let _root = RunFolder::claim(&c.out, "--out", false, a.overwrite)?;
    let mut done = Vec::new();
    let mut interrupted = None;
    for &seed in &a.seeds {
        let t = CylinderTest {
            seed,
            ..base.clone()
        };
        let dir = c.out.join(format!("seed-{seed}"));
        let out = run_in_own_folder(c.name, &t, &dir, a)?;
        if out.summary.stop_reason == "interrupted" {
            interrupted = Some(crate::DembondError::Interrupted(format!(
                "seed {seed} left out of the statistics (resume it with `dembond {} --resume --out {}`)",
                c.name,
                dir.display()
            )));
            break;
        }
        done.push((seed, out.summary));
    }
    if done.is_empty() {
        return interrupted.map_or(Ok(()), Err);
    }
    let runs: Vec<(u64, &cylinder::Summary)> = done.iter().map(|(k, s)| (*k, s)).collect();
    let st = SeedStatistics::of(&runs);
    let path = c.out.join("seeds_summary.json");
    let json = serde_json::to_string_pretty(&st)
        .map_err(|e| crate::DembondError::Other(format!("seeds_summary.json: {e}")))?;
    std::fs::write(&path, json)
        .map_err(|e| crate::DembondError::Other(format!("{}: {e}", path.display())))?;
    let line = |name: &str, m: &cylinder::MeanSd, scale: f64, digits: usize, unit: &str| {
        let f = |v: f64| format!("{:.*}", digits, v * scale);
        let all: Vec<String> = m.values.iter().map(|&v| f(v)).collect();
        println!(
            "{name}: {} ± {}{unit}  ({})",
            f(m.mean),
            f(m.sd),
            all.join(", ")
        );
    };
    println!(
        "over seeds {:?} (mean ± sample standard deviation):",
        st.seeds
    );
    if base.loading == cylinder::Loading::Brazilian {
        line(
            "tensile strength 2P/(πDt)",
            &st.peak_stress_pa,
            1e-6,
            3,
            " MPa",
        );
        line("δ/D at peak", &st.strain_at_peak, 1.0, 5, "");
        println!("statistics in {}", path.display());
        return interrupted.map_or(Ok(()), Err);
    }
    line("peak stress", &st.peak_stress_pa, 1e-6, 2, " MPa");
    line("strain at peak", &st.strain_at_peak, 1.0, 5, "");
    line("Young's modulus", &st.young_modulus_pa, 1e-9, 2, " GPa");
    line(
        "Poisson's ratio (thesis gauge)",
        &st.poisson_ratio,
        1.0,
        3,
        "",
    );
    line(
        "Poisson's ratio (surface fit)",
        &st.poisson_ratio_surface,
        1.0,
        3,
        "",
    );
    println!("statistics in {}", path.display());
    interrupted.map_or(Ok(()), Err)
}

/// Runs (or resumes) one test with its outputs in `out_dir`, with a progress bar unless
/// `quiet`, and prints its summary and warnings.
/// The error of an interrupted cylinder run: where it stopped and how to go on.
fn interrupted_cylinder(out: &cylinder::Outcome, c: &LabCommand) -> crate::DembondError {
    let s = &out.summary;
    crate::DembondError::Interrupted(format!(
        "{} stopped at step {} ({} records); outputs so far and a checkpoint in {}: \
         continue with `dembond {} --resume --out {}`",
        c.name,
        s.steps,
        out.records.len(),
        c.out.display(),
        c.name,
        c.out.display()
    ))
}

fn run_one_cylinder(
    t: &CylinderTest,
    out_dir: &std::path::Path,
    quiet: bool,
    checkpoint: Option<Resumed>,
) -> crate::Result<cylinder::Outcome> {
    // Under mpirun, rank 0 hands the test to the other ranks and runs it split.
    #[cfg(feature = "mpi")]
    if split::leading() {
        let resume_dir = checkpoint.is_some().then_some(out_dir);
        let led = split::lead(t, resume_dir, |comm, opts| {
            run_one_cylinder_on(t, out_dir, quiet, checkpoint, Some((comm, opts)))
        });
        return led.expect("this process leads");
    }
    run_one_cylinder_on::<crate::dist::SingleRank>(t, out_dir, quiet, checkpoint, None)
}

/// [`run_one_cylinder`], its world split over the ranks of `split` if given (this is
/// rank 0's part: it writes everything).
fn run_one_cylinder_on<C: crate::dist::Comm>(
    t: &CylinderTest,
    out_dir: &std::path::Path,
    quiet: bool,
    checkpoint: Option<Resumed>,
    split: Option<(C, crate::dist::DistOptions)>,
) -> crate::Result<cylinder::Outcome> {
    use crate::lab::cylinder_checkpoint;
    let resume = checkpoint.is_some();
    let brazilian = t.loading == cylinder::Loading::Brazilian;
    let specimen = if brazilian {
        format!(
            "brazilian{}: disc D {:.1} × t {:.1} mm",
            if resume { " (resumed)" } else { "" },
            2e3 * t.specimen_radius_m,
            t.specimen_height_m * 1e3
        )
    } else {
        format!(
            "{}{}: {:.0} × {:.1} mm specimen{}",
            if t.loading == cylinder::Loading::Triaxial {
                "triaxial"
            } else {
                "cylinder"
            },
            if resume { " (resumed)" } else { "" },
            t.specimen_height_m * 1e3,
            t.specimen_radius_m * 1e3,
            if t.loading == cylinder::Loading::Triaxial {
                format!(", confining pressure {} MPa", t.confining_pa / 1e6)
            } else {
                String::new()
            }
        )
    };
    eprintln!(
        "{specimen}, preset {} ({}), {}, {} mm/ms; output {}",
        t.preset,
        if t.preset == "default" {
            "bonds and particles calibrated at 1.25 mm to the thesis's Table 15 targets, docs/calibration.md; --preset thesis-parameters for its Table 13"
        } else {
            "the thesis's Table 11-13 parameters"
        },
        match &t.sizes {
            None => format!("particle radius {} mm", t.particle_radius_m * 1e3),
            Some(d) => format!(
                "particle radii {}–{} mm from --distribution (nominal {} mm)",
                d.min_radius_m() * 1e3,
                d.max_radius_m() * 1e3,
                t.particle_radius_m * 1e3
            ),
        },
        t.loading_rate_m_s,
        out_dir.display()
    );
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new((t.max_strain * 1e6) as u64)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} µε  {msg}  (left to max strain: {eta})",
        )
        .unwrap(),
    );
    let b2 = bar.clone();
    let progress: ProgressFn = Box::new(move |r, peak| {
        b2.set_position((r.axial_strain * 1e6).max(0.0) as u64);
        b2.set_message(format!(
            "σ {:.2} MPa (peak {:.2}), broken {} T / {} S",
            r.stress_pa / 1e6,
            peak / 1e6,
            r.broken_tension,
            r.broken_shear
        ));
    });
    if let Some((comm, opts)) = &split {
        say_split(comm.size(), opts);
    }
    let out = if let Some(resumed) = checkpoint {
        let stop = crate::cli::interrupt::install();
        match (resumed, split) {
            (Resumed::Split(saved, time_s), Some((comm, opts))) => {
                cylinder_checkpoint::resume_split(
                    out_dir,
                    (&saved, time_s),
                    Some(progress),
                    &stop,
                    comm,
                    opts,
                )
            }
            (Resumed::Whole(loaded), None) => {
                cylinder_checkpoint::resume_loaded(out_dir, *loaded, Some(progress), &stop)
            }
            // `check_cylinder_resume` reads a split run's checkpoint as `Split` and
            // one process's as `Whole`, by the same `split::leading()` that gives
            // `split` here.
            _ => unreachable!("a resume read for the other kind of run"),
        }
    } else {
        let specimen = match cylinder::make_specimen(t) {
            Ok(s) => s,
            Err(e) => {
                // The other ranks, which make no specimen, wait to hear it.
                if let Some((mut comm, _)) = split {
                    crate::dist::first_unready(&mut comm, false);
                }
                return Err(e);
            }
        };
        eprintln!(
            "packed {} particles, density {:.2} % in {:.1} s",
            specimen.radii.len(),
            100.0 * specimen.density,
            specimen.wall_s
        );
        match split {
            Some((comm, opts)) => cylinder_checkpoint::run_in_dir_split(
                t,
                &specimen,
                out_dir,
                Some(progress),
                &crate::cli::interrupt::install(),
                comm,
                opts,
            ),
            None => cylinder_checkpoint::run_in_dir(
                t,
                &specimen,
                out_dir,
                Some(progress),
                &crate::cli::interrupt::install(),
            ),
        }
    };
    bar.finish_and_clear();
    let out = out?;
    let s = &out.summary;
    if s.stop_reason == "interrupted" {
        // No peak, modulus or plate check for a run that has not finished.
        return Ok(out);
    }
    for w in &s.warnings {
        eprintln!("warning: {w}");
    }
    let peak_gap = 1.0 - s.bottom_plate_peak_stress_pa / s.peak_stress_pa;
    // Measured (docs/validation.md): 3-8 % rms and peaks within 5 % at 0.3 mm/ms,
    // where the tenfold slower rate moves the strength by about 1 %.
    if s.plate_force_imbalance_rms > 0.1 || peak_gap.abs() > 0.05 {
        eprintln!(
            "warning: not quasi-static: the plates' stresses differ by {:.1} % (rms over the loading branch) and their peaks by {:.1} %; check the result at a slower --rate-mm-per-ms (docs/validation.md, quasi-static check)",
            100.0 * s.plate_force_imbalance_rms,
            100.0 * peak_gap
        );
    }
    let result = if brazilian {
        format!(
            "tensile strength σt = 2P/(πDt) {:.3} MPa at peak load P {:.3} kN, δ/D {:.5}; {:.0} % of the broken bonds within D/6 of the loaded diameter (about 42 % for damage spread evenly)",
            s.peak_stress_pa / 1e6,
            s.peak_load_n / 1e3,
            s.strain_at_peak,
            100.0 * s.broken_bonds_central_band_fraction
        )
    } else if t.loading == cylinder::Loading::Triaxial {
        format!(
            "confining σ3 {:.2} MPa ({} steps to settle); peak deviator q {:.2} MPa (σ1 {:.2} MPa) at axial strain {:.5}; secant modulus of q {:.2} GPa; Poisson's ratio {:.3} (thesis gauge), {:.3} (surface fit)",
            s.confining_pa / 1e6,
            s.consolidation_steps,
            s.peak_stress_pa / 1e6,
            (s.peak_stress_pa + s.confining_pa) / 1e6,
            s.strain_at_peak,
            s.young_modulus_pa / 1e9,
            s.poisson_ratio,
            s.poisson_ratio_surface,
        )
    } else {
        format!(
            "peak stress {:.2} MPa at strain {:.5}; Young's modulus {:.2} GPa; Poisson's ratio {:.3} (thesis gauge), {:.3} (surface fit)",
            s.peak_stress_pa / 1e6,
            s.strain_at_peak,
            s.young_modulus_pa / 1e9,
            s.poisson_ratio,
            s.poisson_ratio_surface,
        )
    };
    println!(
        "{} particles, {} bonds, packing {:.2} %\n\
         {result}\n\
         broken bonds: {} tension, {} shear{}; stopped: {}\n\
         {} steps of {:.3e} s in {:.1} s ({:.3e} particle-steps/s)\n\
         {}\n\
         outputs in {}",
        s.particles,
        s.bonds,
        100.0 * s.packing_density,
        s.broken_bonds_tension,
        s.broken_bonds_shear,
        if s.broken_bonds_tension + s.broken_bonds_shear > 0 {
            format!(
                ", {:.0} % within two diameters of a plate",
                100.0 * s.broken_bonds_near_plates_fraction
            )
        } else {
            String::new()
        },
        s.stop_reason,
        s.steps,
        s.dt_s,
        s.wall_s,
        s.particle_steps_per_s,
        if s.peak_stress_pa > 0.0 && s.kinetic_over_work_at_peak.is_finite() {
            format!(
                "quasi-static check: KE/work at the peak {:.2e}; top and bottom plate stresses differ by {:.1} % rms before the peak, peaks {:.2} / {:.2} MPa",
                s.kinetic_over_work_at_peak,
                100.0 * s.plate_force_imbalance_rms,
                s.peak_stress_pa / 1e6,
                s.bottom_plate_peak_stress_pa / 1e6
            )
        } else {
            "quasi-static check: none (the specimen carried no load)".to_string()
        },
        out_dir.display()
    );
    if !s.ranks.is_empty() {
        eprintln!(
            "rank  owned  ghosts peers   pairs   bonds  bonds+contacts+gather+integrate (s)  exchange  gather  redistribute (s, times)  pair lists (full/partial)"
        );
        for r in &s.ranks {
            let st = &r.stage_s;
            eprintln!(
                "{:4} {:6} {:7} {:5} {:7} {:7}  {:8.2} {:8.2} {:8.2} {:8.2}  {:9.2} {:7.2} {:7.2} ×{}  {}/{}",
                r.rank,
                r.owned,
                r.ghosts,
                r.ghost_peers,
                r.pairs,
                r.bonds,
                st.bonds,
                st.contacts,
                st.gather,
                st.integrate,
                r.exchange_s,
                r.gather_s,
                r.redistribute_s,
                r.redistributions,
                r.pair_list_updates.full,
                r.pair_list_updates.partial
            );
        }
    }
    Ok(out)
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let mut bad = Vec::new();
    for (name, v) in [
        ("--max-particles", cli.max_particles),
        ("--max-steps", cli.max_steps),
        ("--max-output-gb", cli.max_output_gb),
        ("--max-frames", cli.max_frames),
    ] {
        crate::check_positive(&mut bad, name, v);
    }
    if let Some(n) = cli.threads
        && n > crate::limits::max_threads()
    {
        bad.push(crate::Problem::new(
            "--threads",
            n,
            &format!(
                "above the maximum of {} (256 or 4 per core, whichever is more)",
                crate::limits::max_threads()
            ),
        ));
    }
    // The engine's switch is also checked at a world's first step (an embedding's);
    // here before anything runs.
    if let Err(p) = crate::engine::world::sweep_from_env() {
        bad.push(p);
    }
    if !bad.is_empty() {
        eprintln!("error: {}", crate::DembondError::Invalid(bad));
        return ExitCode::from(crate::error::EXIT_FAILED);
    }
    crate::limits::set(crate::limits::Limits {
        max_particles: cli.max_particles,
        max_steps: cli.max_steps,
        max_output_bytes: cli.max_output_gb * 1e9,
        max_frames: cli.max_frames,
    });
    // The whole command runs on a worker of the pool: each pass's parallel loop then
    // starts on the calling thread, instead of handing the work to the pool and
    // sleeping until it comes back (two thread wake-ups per pass, measured at 7 % of
    // a one-thread cylinder run).
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = cli.threads {
        builder = builder.num_threads(n);
    }
    // Ranks of one node share its cores: each takes its share unless told.
    #[cfg(feature = "mpi")]
    if cli.threads.is_none() && crate::dist::mpi::launched_ranks() > 1 {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        builder = builder.num_threads((cores / crate::dist::mpi::ranks_on_this_node()).max(1));
    }
    let pool = match builder.build() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: --threads {:?}: {e}", cli.threads);
            return ExitCode::FAILURE;
        }
    };
    #[cfg(feature = "mpi")]
    let layout = if crate::dist::mpi::launched_ranks() > 1 {
        let layout = match &cli.command {
            Command::Cylinder(a) => a.test.decomposition,
            Command::Brazilian(a) => a.test.decomposition,
            Command::Triaxial(a) => a.test.decomposition,
            Command::Sweep(a) => a.test.decomposition,
            Command::Calibrate(_) => DecompositionArgs::default(),
            Command::Run(a) => a.decomposition,
            Command::Pack(_) => {
                eprintln!(
                    "error: `pack` does not run split over ranks (it is serial): run it without mpirun"
                );
                return ExitCode::from(crate::error::EXIT_FAILED);
            }
        };
        Some(layout)
    } else {
        None
    };
    let command = || match &cli.command {
        Command::Cylinder(a) => run_cylinder(&LabCommand::cylinder(a)),
        Command::Brazilian(a) => run_cylinder(&LabCommand::brazilian(a)),
        Command::Triaxial(a) => run_triaxial(a),
        Command::Sweep(a) => run_sweep(a),
        Command::Pack(a) => crate::cli::pack::run(a).map_err(crate::DembondError::Other),
        Command::Run(a) => run_scene(a),
        Command::Calibrate(a) => run_calibrate(a),
    };
    #[cfg(feature = "mpi")]
    let r = pool.install(|| match layout {
        Some(d) => split::run_ranks(
            d.decomposition.unwrap_or_default(),
            d.decomposition_skin_mm,
            command,
        ),
        None => command(),
    });
    #[cfg(not(feature = "mpi"))]
    let r = pool.install(command);
    match r {
        Ok(()) => ExitCode::from(crate::error::EXIT_FINISHED),
        Err(e @ crate::DembondError::Interrupted(_)) => {
            eprintln!("{e}");
            ExitCode::from(crate::error::EXIT_INTERRUPTED)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(crate::error::EXIT_FAILED)
        }
    }
}
