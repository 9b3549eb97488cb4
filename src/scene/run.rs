//! Running a scene: the step loop, stop conditions, recorded outputs, the report.
//!
//! Files (only with an output folder): `particles.csv` (chosen particles),
//! `plates.csv`, `pairs.csv` (chosen pairs: contact and bond force on the second
//! particle), `energies.csv`, `vtk/particles_<step>.vtp` + `vtk/bonds_<step>.vtp`
//! with `particles.pvd` and `bonds.pvd`, and `summary.json` (the [`SceneReport`]).

use super::schema::{Outputs, Scene, Stop};
use crate::dist::Reductions;
use crate::engine::bond::parallel::bond_stresses;
use crate::engine::effects::PassCounters;
use crate::engine::exact_sum::ExactSum;
use crate::engine::state::Vec3;
use crate::engine::timestep::CriticalStep;
use crate::engine::world::{
    Energies, PairForces, PairListUpdates, ParticleRow, StageSeconds, World,
};
use crate::error::{DembondError, Result};
use crate::io::csv::Field;
use crate::io::vtk::{self, DataArray, PvdCollection};
use crate::io::{CsvLog, write_json};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What a run did.
#[derive(Clone, Debug, Serialize)]
pub struct SceneReport {
    /// Scene name.
    pub name: String,
    /// Which stop condition ended the run.
    pub stop_reason: String,
    /// Warnings: sanity checks allowed to pass (`checks.allow`), in order, then an
    /// under-resolved contact warning.
    pub warnings: Vec<String>,
    /// How many steps the contacts that ended lasted (fewest, median).
    pub contact_steps: crate::engine::contact::ContactStepsReport,
    /// What set the time step (stability, or a resolution target).
    pub time_step_rule: String,
    /// Steps taken.
    pub steps: u64,
    /// Simulated time (s).
    pub time_s: f64,
    /// Time step (s).
    pub dt_s: f64,
    /// Critical time step (s) and what limits it.
    pub critical_dt_s: f64,
    /// What limits the critical step.
    pub critical_limit: String,
    /// Particles.
    pub particles: usize,
    /// Bonds formed at the start.
    pub bonds_initial: usize,
    /// Bonds intact at the end.
    pub bonds_intact: usize,
    /// Bonds broken in tension.
    pub bonds_broken_tension: usize,
    /// Bonds broken in shear.
    pub bonds_broken_shear: usize,
    /// Largest bond stress ratio max(σ/σ̄c, τ/τ̄c) at the end (0 without bonds).
    pub max_bond_stress_ratio: f64,
    /// Energies at the end.
    pub energies: Energies,
    /// Items processed per pass.
    pub counters: PassCounters,
    /// Plates at the end.
    pub plates: Vec<PlateReport>,
    /// Wall time of the step loop (s).
    pub wall_s: f64,
    /// Wall time per stage of the step loop (s).
    pub stage_wall_s: StageSeconds,
    /// How the pair list was brought up to date (full rebuilds, partial refreshes).
    #[serde(default)]
    pub pair_list_updates: PairListUpdates,
    /// Which source listed the candidate pairs (this rank's world's, split).
    #[serde(default)]
    pub pair_source: crate::engine::pairs::PairSourceKind,
    /// Each rank's load when the world was split over ranks (`mpirun`): particles,
    /// ghosts, pairs, bonds, slab, stage times, exchanges (rank 0's stages are
    /// `stage_wall_s`). Empty for one world.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub ranks: Vec<crate::dist::RankLoad>,
    /// Sphere–sphere pairs touching (overlap > 0) at the end.
    pub touching_contacts: usize,
    /// Sphere–plate pairs touching at the end.
    pub touching_plate_contacts: usize,
    /// Centre of mass of all particles at the end (m).
    pub centre_of_mass_m: [f64; 3],
    /// Files written.
    pub files: Vec<PathBuf>,
}

/// What a running scene reports to its driver (about every two seconds).
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    /// Steps taken.
    pub step: u64,
    /// Simulated time (s).
    pub time_s: f64,
    /// Fraction of the run done, where the stop condition has a time or step count.
    pub fraction: Option<f64>,
    /// Kinetic energy (J).
    pub kinetic_energy_j: f64,
    /// Particle-steps per second of wall time since the start.
    pub particle_steps_per_s: f64,
}

/// What drives a run besides the scene: a progress callback and a stop request.
#[derive(Default)]
pub struct RunHooks<'a> {
    /// Called about every two seconds of wall time.
    pub progress: Option<&'a mut dyn FnMut(&Progress)>,
    /// Polled every step: when set, the run stops with `stop_reason` "interrupted" and
    /// writes its outputs as at any other stop.
    pub stop: Option<&'a crate::stop::StopFlag>,
}

/// A plate at the end of a run.
#[derive(Clone, Debug, Serialize)]
pub struct PlateReport {
    /// Name.
    pub name: String,
    /// Force received from the particles (N).
    pub reaction_n: [f64; 3],
    /// Displacement since the start (m).
    pub displacement_m: [f64; 3],
}

/// A finished run: the report and the world in its final state.
pub struct SceneRun {
    /// The report.
    pub report: SceneReport,
    /// The world after the last step.
    pub world: World,
}

/// Sphere pairs with overlap > 0 now.
pub fn touching_contacts(w: &World) -> usize {
    touching_contacts_of(w, |_| true)
}

/// Sphere pairs with overlap > 0 now whose first particle is `counted` (a split
/// world's part counts those whose first particle it owns).
fn touching_contacts_of(w: &World, counted: impl Fn(usize) -> bool) -> usize {
    let (x, r) = (&w.state().position, &w.model().radius);
    w.contacts()
        .pairs
        .iter()
        .filter(|&&[i, j]| {
            let (i, j) = (i as usize, j as usize);
            counted(i) && (x[j] - x[i]).norm() < r[i] + r[j]
        })
        .count()
}

/// Sphere–plate pairs with overlap > 0 now.
pub fn touching_plate_contacts(w: &World) -> usize {
    touching_plate_contacts_of(w, |_| true)
}

/// Sphere–plate pairs with overlap > 0 now whose particle is `counted`.
fn touching_plate_contacts_of(w: &World, counted: impl Fn(usize) -> bool) -> usize {
    let (x, r) = (&w.state().position, &w.model().radius);
    w.plate_contacts()
        .pairs
        .iter()
        .filter(|&&[i, k]| {
            let (_, d) = crate::engine::contact::sphere_plate(
                &x[i as usize],
                &w.plates()[k as usize].view(),
            );
            counted(i as usize) && d < r[i as usize]
        })
        .count()
}

/// Mass-weighted centre of all particles (m): Σ mₖ xₖ / Σ mₖ, each sum exact
/// ([`ExactSum`]: the same bits in any order, so on any number of ranks).
pub fn centre_of_mass(w: &World) -> [f64; 3] {
    let [m, mx, my, mz] = centre_of_mass_sums(w, |_| true);
    centre_of_mass_from([m.value(), mx.value(), my.value(), mz.value()])
}

/// Σ m, Σ m x, Σ m y, Σ m z over the `counted` particles, exact.
fn centre_of_mass_sums(w: &World, counted: impl Fn(usize) -> bool) -> [ExactSum; 4] {
    let (x, m) = (&w.state().position, &w.model().mass);
    let mut sums: [ExactSum; 4] = std::array::from_fn(|_| ExactSum::new());
    for k in (0..w.len()).filter(|&k| counted(k)) {
        sums[0].add(m[k]);
        for (s, mx) in sums[1..].iter_mut().zip((x[k] * m[k]).iter()) {
            s.add(*mx);
        }
    }
    sums
}

fn centre_of_mass_from([m, mx, my, mz]: [f64; 4]) -> [f64; 3] {
    if m > 0.0 {
        [mx / m, my / m, mz / m]
    } else {
        [0.0; 3]
    }
}

/// Largest max(σ/σ̄c, τ/τ̄c) over intact bonds.
pub fn max_bond_stress_ratio(w: &World) -> f64 {
    w.bonds()
        .props()
        .iter()
        .zip(w.bonds().loads())
        .map(|(p, l)| crate::engine::bond::stress_ratio(p, &l))
        .fold(0.0, f64::max)
}

fn io(context: &str) -> impl Fn(std::io::Error) -> DembondError + '_ {
    move |e| DembondError::Io {
        context: context.to_string(),
        source: e,
    }
}

/// What one record of a scene writes: read from one world, or from the ranks of a
/// split one that own each piece (no gather of the world).
struct SceneReading {
    step: u64,
    time_s: f64,
    /// `outputs.particles`, and each one's state.
    particle_ids: Vec<usize>,
    particles: Vec<ParticleRow>,
    /// Each plate's reaction and displacement.
    plates: Vec<(Vec3, Vec3)>,
    /// `outputs.pairs`, in order.
    pairs: Vec<PairRow>,
    /// With `outputs.energies` only.
    energies: Option<Energies>,
    bonds_intact: usize,
    bonds_broken: usize,
}

/// One of `outputs.pairs` `[i, j]` as given: gap, and the contact's and bond's force
/// on `j` (zero contact force if it does not touch).
struct PairRow {
    ij: [usize; 2],
    gap_m: f64,
    contact: Vec3,
    bonded: bool,
    /// Zero (signed as the pair) without a bond.
    bond: Vec3,
}

impl PairRow {
    /// From the two particles' rows and the forces on the pair's higher-numbered
    /// particle (as a world stores them), signed for the pair as given.
    fn new(ij: [usize; 2], pi: &ParticleRow, pj: &ParticleRow, f: &PairForces) -> Self {
        let sign = if ij[0] < ij[1] { 1.0 } else { -1.0 };
        PairRow {
            ij,
            gap_m: (pj.position - pi.position).norm() - pi.radius - pj.radius,
            contact: f.contact * sign,
            bonded: f.bond.is_some(),
            bond: f.bond.unwrap_or_else(Vec3::zeros) * sign,
        }
    }
}

impl SceneReading {
    /// The record of the outputs `o` at `step`, from the rows of the particles `ids`
    /// (sorted: `o.particles` and every chosen pair's two) and each chosen pair's
    /// forces, in `o.pairs`' order.
    #[allow(clippy::too_many_arguments)]
    fn new(
        o: &Outputs,
        (step, time_s): (u64, f64),
        ids: &[u32],
        rows: &[ParticleRow],
        forces: &[PairForces],
        plates: &[crate::engine::plates::Plate],
        energies: Option<Energies>,
        (bonds_intact, bonds_broken): (usize, usize),
    ) -> Self {
        let row = |i: usize| &rows[ids.binary_search(&(i as u32)).expect("asked for")];
        SceneReading {
            step,
            time_s,
            particle_ids: o.particles.clone(),
            particles: o.particles.iter().map(|&i| *row(i)).collect(),
            plates: plates
                .iter()
                .map(|p| (p.reaction, p.displacement))
                .collect(),
            pairs: o
                .pairs
                .iter()
                .zip(forces)
                .map(|(&[i, j], f)| PairRow::new([i, j], row(i), row(j), f))
                .collect(),
            energies,
            bonds_intact,
            bonds_broken,
        }
    }
}

/// The particles a record reads (`o.particles` and every chosen pair's two, sorted,
/// once each) and the chosen pairs as `[lower, higher]`.
fn read_ids(o: &Outputs) -> (Vec<u32>, Vec<[u32; 2]>) {
    let mut ids: Vec<u32> = o
        .particles
        .iter()
        .chain(o.pairs.iter().flatten())
        .map(|&i| i as u32)
        .collect();
    ids.sort_unstable();
    ids.dedup();
    let pairs = o
        .pairs
        .iter()
        .map(|&[i, j]| [i.min(j) as u32, i.max(j) as u32])
        .collect();
    (ids, pairs)
}

/// The record of `w` now.
fn reading_of(w: &World, o: &Outputs) -> SceneReading {
    let (ids, pairs) = read_ids(o);
    let rows: Vec<ParticleRow> = ids.iter().map(|&i| w.particle_row(i as usize)).collect();
    let forces: Vec<PairForces> = pairs.iter().map(|&p| w.pair_forces(p)).collect();
    let s = w.state();
    SceneReading::new(
        o,
        (s.step, s.time_s),
        &ids,
        &rows,
        &forces,
        w.plates(),
        o.energies.then(|| w.energies()),
        (w.bonds().len(), w.bonds().broken.len()),
    )
}

/// The record of a split world now, on rank 0 (`None` on the others): the chosen
/// particles and pairs from their owners, the energies and bond counts as
/// reductions. Collective.
fn split_reading_of<C: crate::dist::Comm>(
    d: &mut crate::dist::DistWorld<C>,
    o: &Outputs,
) -> Result<Option<SceneReading>> {
    let (ids, pairs) = read_ids(o);
    let rows = d.particle_rows(&ids)?;
    let forces = d.pair_forces(&pairs)?;
    let energies = if o.energies { Some(d.energies()) } else { None };
    let counts = if o.energies {
        (d.bonds_intact(), d.bonds_broken())
    } else {
        (0, 0)
    };
    let (Some(rows), Some(forces)) = (rows, forces) else {
        return Ok(None);
    };
    let s = d.local().state();
    Ok(Some(SceneReading::new(
        o,
        (s.step, s.time_s),
        &ids,
        &rows,
        &forces,
        d.plates(),
        energies,
        counts,
    )))
}

struct Recorders {
    dir: PathBuf,
    particles: Option<CsvLog>,
    plates: Option<CsvLog>,
    pairs: Option<CsvLog>,
    energies: Option<CsvLog>,
    vtk: Option<(PvdCollection, PvdCollection)>,
    files: Vec<PathBuf>,
}

impl Recorders {
    fn open(dir: &Path, o: &Outputs, w: &World) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(io("creating the output folder"))?;
        let mut files = Vec::new();
        let mut csv = |name: &str, header: &[&str]| -> Result<CsvLog> {
            let p = dir.join(name);
            files.push(p.clone());
            CsvLog::create(&p, header).map_err(io(name))
        };
        let particles = (!o.particles.is_empty())
            .then(|| {
                csv(
                    "particles.csv",
                    &[
                        "step", "time_s", "particle", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s",
                        "vz_m_s", "wx_rad_s", "wy_rad_s", "wz_rad_s", "fx_n", "fy_n", "fz_n",
                    ],
                )
            })
            .transpose()?;
        let plates = (o.plate_forces && !w.plates().is_empty())
            .then(|| {
                csv(
                    "plates.csv",
                    &[
                        "step", "time_s", "plate", "fx_n", "fy_n", "fz_n", "dx_m", "dy_m", "dz_m",
                    ],
                )
            })
            .transpose()?;
        let pairs = (!o.pairs.is_empty())
            .then(|| {
                csv(
                    "pairs.csv",
                    &[
                        "step",
                        "time_s",
                        "i",
                        "j",
                        "gap_m",
                        "contact_fx_n",
                        "contact_fy_n",
                        "contact_fz_n",
                        "bonded",
                        "bond_fx_n",
                        "bond_fy_n",
                        "bond_fz_n",
                    ],
                )
            })
            .transpose()?;
        let energies = o
            .energies
            .then(|| {
                csv(
                    "energies.csv",
                    &[
                        "step",
                        "time_s",
                        "kinetic_translation_j",
                        "kinetic_rotation_j",
                        "bond_strain_j",
                        "contact_strain_j",
                        "gravity_potential_j",
                        "plate_work_j",
                        "bonds_intact",
                        "bonds_broken",
                    ],
                )
            })
            .transpose()?;
        let vtk = match o.vtk_every_steps {
            Some(_) => {
                std::fs::create_dir_all(dir.join("vtk")).map_err(io("creating vtk/"))?;
                let a = PvdCollection::create(dir.join("particles.pvd")).map_err(io("pvd"))?;
                let b = PvdCollection::create(dir.join("bonds.pvd")).map_err(io("pvd"))?;
                files.push(dir.join("particles.pvd"));
                files.push(dir.join("bonds.pvd"));
                Some((a, b))
            }
            None => None,
        };
        Ok(Recorders {
            dir: dir.to_path_buf(),
            particles,
            plates,
            pairs,
            energies,
            vtk,
            files,
        })
    }

    fn record(&mut self, r: &SceneReading) -> Result<()> {
        let (step, t) = (r.step, r.time_s);
        if let Some(log) = &mut self.particles {
            for (&i, p) in r.particle_ids.iter().zip(&r.particles) {
                let mut row: Vec<Field> = vec![step.into(), t.into(), i.into()];
                for q in [p.position, p.velocity, p.angular_velocity, p.force] {
                    row.extend([Field::F64(q.x), Field::F64(q.y), Field::F64(q.z)]);
                }
                log.append_fields(&row).map_err(io("particles.csv"))?;
            }
        }
        if let Some(log) = &mut self.plates {
            for (k, (f, d)) in r.plates.iter().enumerate() {
                log.append_fields(&[
                    step.into(),
                    t.into(),
                    k.into(),
                    f.x.into(),
                    f.y.into(),
                    f.z.into(),
                    d.x.into(),
                    d.y.into(),
                    d.z.into(),
                ])
                .map_err(io("plates.csv"))?;
            }
        }
        if let Some(log) = &mut self.pairs {
            for p in &r.pairs {
                let fb = p.bond;
                log.append_fields(&[
                    step.into(),
                    t.into(),
                    p.ij[0].into(),
                    p.ij[1].into(),
                    p.gap_m.into(),
                    p.contact.x.into(),
                    p.contact.y.into(),
                    p.contact.z.into(),
                    (p.bonded as u64).into(),
                    fb.x.into(),
                    fb.y.into(),
                    fb.z.into(),
                ])
                .map_err(io("pairs.csv"))?;
            }
        }
        if let (Some(log), Some(e)) = (&mut self.energies, &r.energies) {
            log.append_fields(&[
                step.into(),
                t.into(),
                e.kinetic_translation_j.into(),
                e.kinetic_rotation_j.into(),
                e.bond_strain_j.into(),
                e.contact_strain_j.into(),
                e.gravity_potential_j.into(),
                e.plate_work_j.into(),
                r.bonds_intact.into(),
                r.bonds_broken.into(),
            ])
            .map_err(io("energies.csv"))?;
        }
        Ok(())
    }

    fn frame(&mut self, w: &World) -> Result<()> {
        let Some((pp, bp)) = &mut self.vtk else {
            return Ok(());
        };
        let step = w.state().step;
        let (name, bname) = (
            format!("vtk/particles_{step:08}.vtp"),
            format!("vtk/bonds_{step:08}.vtp"),
        );
        let f = SceneFrame::of(w, &crate::dist::FramePiece::whole(w), false);
        f.frame()
            .write_whole(&self.dir.join(&name), &self.dir.join(&bname))
            .map_err(io("vtk frame"))?;
        pp.push(w.state().time_s, &name)
            .map_err(io("particles.pvd"))?;
        bp.push(w.state().time_s, &bname).map_err(io("bonds.pvd"))?;
        self.files.push(self.dir.join(name));
        self.files.push(self.dir.join(bname));
        Ok(())
    }

    /// Puts together the pieces of the frame at the step of `w` (rank 0's world, whose
    /// `piece` has the arrays every piece has) that `ranks` ranks wrote.
    fn pieces_written(
        &mut self,
        w: &World,
        piece: &crate::dist::FramePiece,
        ranks: usize,
    ) -> Result<()> {
        let Some((pp, bp)) = &mut self.vtk else {
            return Ok(());
        };
        let step = w.state().step;
        let f = SceneFrame::of(w, piece, true);
        let sources = |kind: &str| -> Vec<String> {
            (0..ranks)
                .map(|r| format!("{kind}_{step:08}_{r}.vtp"))
                .collect()
        };
        let (name, bname) = (
            format!("vtk/particles_{step:08}.pvtp"),
            format!("vtk/bonds_{step:08}.pvtp"),
        );
        f.frame()
            .write_index(
                &self.dir.join(&name),
                &self.dir.join(&bname),
                &sources("particles"),
                &sources("bonds"),
            )
            .map_err(io("vtk frame"))?;
        pp.push(w.state().time_s, &name)
            .map_err(io("particles.pvd"))?;
        bp.push(w.state().time_s, &bname).map_err(io("bonds.pvd"))?;
        let vtk = self.dir.join("vtk");
        for piece in sources("particles").into_iter().chain(sources("bonds")) {
            self.files.push(vtk.join(piece));
        }
        self.files.push(self.dir.join(name));
        self.files.push(self.dir.join(bname));
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        for log in [
            &mut self.particles,
            &mut self.plates,
            &mut self.pairs,
            &mut self.energies,
        ]
        .into_iter()
        .flatten()
        {
            log.flush_batch().map_err(io("flushing CSV"))?;
        }
        Ok(())
    }
}

/// Why to stop now, if at all.
fn should_stop<W: SceneWorld>(w: &mut W, st: &Stop) -> Option<String> {
    let (step, time_s, dt) = {
        let s = w.here().state();
        (s.step, s.time_s, w.here().dt())
    };
    if let Some(n) = st.steps
        && step >= n
    {
        return Some(format!("steps: {n}"));
    }
    if let Some(t) = st.time_s
        && time_s >= t - 0.5 * dt
    {
        return Some(format!("time_s: {t:e}"));
    }
    if let Some(n) = st.bonds_broken_at_least
        && w.bonds_broken() >= n
    {
        return Some(format!("bonds_broken_at_least: {n}"));
    }
    if step < st.min_steps.max(1) {
        return None;
    }
    if let Some(k) = st.kinetic_energy_below_j {
        let e = w.kinetic_energy_j();
        if e < k {
            return Some(format!("kinetic_energy_below_j: {e:e} < {k:e}"));
        }
    }
    if let Some(r) = st.bond_stress_ratio_above {
        let m = w.max_bond_stress_ratio();
        if m >= r {
            return Some(format!("bond_stress_ratio_above: {m} ≥ {r}"));
        }
    }
    None
}

/// Runs a checked scene's world to its stop condition, recording into `out_dir`.
pub fn run_world(scene: &Scene, world: World, out_dir: Option<&Path>) -> Result<SceneRun> {
    run_world_with(scene, world, out_dir, RunHooks::default())
}

/// The fraction of the run done by the stop condition's time or step count.
fn fraction_done(w: &World, stop: &Stop) -> Option<f64> {
    let by_time = stop.time_s.map(|t| w.state().time_s / t);
    let by_steps = stop.steps.map(|n| w.state().step as f64 / n as f64);
    match (by_time, by_steps) {
        (Some(a), Some(b)) => Some(a.max(b).min(1.0)),
        (a, b) => a.or(b).map(|f| f.min(1.0)),
    }
}

/// A scene frame's arrays over one [`crate::dist::FramePiece`]: particles with radius,
/// velocity, spin and bond count (and, in a split run's piece, their whole-world
/// numbers, `id`); the intact bonds as lines with their stress ratio.
struct SceneFrame {
    geometry: crate::dist::frame::PieceGeometry,
    radius: Vec<f64>,
    vel: Vec<[f64; 3]>,
    om: Vec<[f64; 3]>,
    coord: Vec<i32>,
    lines: Vec<[u32; 2]>,
    ratio: Vec<f64>,
}

impl SceneFrame {
    fn of(w: &World, piece: &crate::dist::FramePiece, with_ids: bool) -> Self {
        let s = w.state();
        let v3 = |v: crate::engine::state::Vec3| [v.x, v.y, v.z];
        let rows = &piece.rows;
        let coord = w.bonds().coordination();
        let (props, bonds) = (w.bonds().props(), w.bonds());
        SceneFrame {
            geometry: piece.geometry(w, with_ids),
            radius: rows.iter().map(|&k| w.model().radius[k]).collect(),
            vel: rows.iter().map(|&k| v3(s.velocity[k])).collect(),
            om: rows.iter().map(|&k| v3(s.angular_velocity[k])).collect(),
            coord: rows.iter().map(|&k| coord[k] as i32).collect(),
            lines: piece.bonds.iter().map(|b| b.1).collect(),
            ratio: piece
                .bonds
                .iter()
                .map(|&(b, _)| {
                    let p = &props[b];
                    let (s, t) = bond_stresses(p, &bonds.load(b));
                    (s / p.tensile_strength).max(t / p.shear_strength)
                })
                .collect(),
        }
    }

    fn frame(&self) -> vtk::Frame<'_> {
        let g = &self.geometry;
        vtk::Frame {
            points: &g.points,
            ids: g.ids.as_deref(),
            particle_data: vec![
                DataArray::f64("radius_m", &self.radius),
                DataArray::vec3("velocity_m_s", &self.vel),
                DataArray::vec3("angular_velocity_rad_s", &self.om),
                DataArray::i32("bonds", &self.coord),
            ],
            bond_points: &g.bond_points,
            bond_point_ids: g.bond_point_ids.as_deref(),
            bonds: &self.lines,
            bond_data: vec![DataArray::f64("stress_ratio", &self.ratio)],
        }
    }
}

/// The frame due now: drawn whole by one world; split, each rank writes its piece into
/// rank 0's folder (`vtk/particles_SSSSSSSS_R.vtp`, `vtk/bonds_SSSSSSSS_R.vtp`) and rank
/// 0 puts them together in `.pvtp` files its collections list, with no gather
/// ([`crate::dist::DistWorld::frame_piece`]). A rank that cannot write its piece stops
/// the run on every rank, naming itself.
fn scene_frame<W: SceneWorld>(w: &mut W, rec: &mut Option<Recorders>) -> Result<()> {
    let Some((piece, rank, ranks)) = w.frame_piece()? else {
        // One world: drawn whole.
        if let Some(r) = rec {
            r.frame(w.here())?;
        }
        return Ok(());
    };
    let mine = rec
        .as_ref()
        .filter(|r| r.vtk.is_some())
        .map(|r| r.dir.clone());
    let Some(dir) = w.share_dir(mine)? else {
        return Ok(());
    };
    let step = w.here().state().step;
    let f = SceneFrame::of(w.here(), &piece, true);
    let written = f
        .frame()
        .write(
            &dir.join(format!("vtk/particles_{step:08}_{rank}.vtp")),
            &dir.join(format!("vtk/bonds_{step:08}_{rank}.vtp")),
        )
        .map_err(io("vtk frame"));
    if let Some(r) = w.first_failed(written.is_ok()) {
        return written.and(Err(DembondError::Other(format!(
            "rank {r} could not write its piece of the VTK frame at step {step} into {} (the output folder must be one every rank can write)",
            dir.display()
        ))));
    }
    if let Some(r) = rec {
        r.pieces_written(w.here(), &piece, ranks)?;
    }
    Ok(())
}

/// The run's steps, output bytes and frames, estimated from the stop rule and the time
/// step, against [`crate::limits`] (E = 1e308 gave a step of 5e-156 s and wrote 4.4 GB
/// of CSV in a minute).
fn check_limits(scene: &Scene, w: &World, writes: bool) -> Result<()> {
    let st = &scene.stop;
    let by_time = st.time_s.map(|t| t / w.dt());
    let by_steps = st.steps.map(|n| n as f64);
    let steps = match (by_time, by_steps) {
        (Some(a), Some(b)) => a.min(b),
        (a, b) => a.or(b).unwrap_or(0.0),
    };
    let limits = crate::limits::current();
    limits.check_steps(
        &format!(
            "stop (time_s / dt = {:?} / {:e} s, steps = {:?})",
            st.time_s,
            w.dt(),
            st.steps
        ),
        steps,
    )?;
    if !writes {
        return Ok(());
    }
    let o = &scene.outputs;
    let rows_per_record = o.particles.len() as f64
        + if o.plate_forces {
            w.plates().len() as f64
        } else {
            0.0
        }
        + o.pairs.len() as f64
        + if o.energies { 1.0 } else { 0.0 };
    let records = steps / o.every_steps as f64 + 2.0;
    let frames = o.vtk_every_steps.map_or(0.0, |v| steps / v as f64 + 2.0);
    limits.check_frames("outputs.vtk_every_steps (frames over the run)", frames)?;
    limits.check_output(
        "outputs (CSV rows and VTK frames over the run)",
        records * rows_per_record * 250.0 + frames * w.len() as f64 * 300.0,
    )
}

/// Like [`run_world`], with a progress callback and a stop request.
pub fn run_world_with(
    scene: &Scene,
    world: World,
    out_dir: Option<&Path>,
    hooks: RunHooks<'_>,
) -> Result<SceneRun> {
    let o = &scene.outputs;
    if !o.groups.is_empty() && out_dir.is_some() {
        return Err(groups_unresolved(o));
    }
    check_limits(scene, &world, out_dir.is_some())?;
    let rec = match out_dir {
        Some(d) => Some(Recorders::open(d, o, &world)?),
        None => None,
    };
    let bonds_initial = world.bonds().len();
    run_on(scene, world, rec, bonds_initial, hooks)
}

fn groups_unresolved(o: &Outputs) -> DembondError {
    DembondError::Invalid(vec![crate::Problem::new(
        "outputs.groups",
        format!("{:?}", o.groups),
        "resolve the groups into outputs.particles first (scene::build_world_and_outputs, as `dembond run` does)",
    )])
}

/// [`run_world_with`] with the world split over the ranks of `comm`
/// ([`crate::dist`]): every rank calls it with the same scene, rank 0 with its world,
/// the output folder and the hooks, the others with `None` and none: rank 0 hands each
/// its part ([`crate::dist::DistWorld::from_root`]), and the particles its outputs
/// record, so no other rank builds or holds the whole world. Every rank first says
/// whether it is ready (rank 0: its world checked and its outputs open); if one is
/// not, every rank returns an error and nothing runs (rank 0, when it could not even
/// build its world, says so with [`crate::dist::first_unready`] before it returns its
/// error). The run takes the steps of one world, and rank 0's outputs and report are
/// its bits, save the diagnostics of the loop (stage times, counters, pair-list
/// updates, contact durations, the critical-step estimate), which are rank 0's part.
/// Records, frames and the report read the whole world's measures from the owners
/// and as reductions, without a gather. Rank 0's [`SceneRun`] is the run's; the
/// others' holds their part.
pub fn run_world_split<C: crate::dist::Comm>(
    scene: &Scene,
    world: Option<World>,
    mut comm: C,
    opts: crate::dist::DistOptions,
    out_dir: Option<&Path>,
    hooks: RunHooks<'_>,
) -> Result<SceneRun> {
    let o = &scene.outputs;
    let rank0 = comm.rank() == 0;
    let ready = match &world {
        _ if !rank0 => Ok(None),
        None => Err(DembondError::Other(
            "rank 0 of a split scene run has no world to hand the others".into(),
        )),
        Some(_) if !o.groups.is_empty() && out_dir.is_some() => Err(groups_unresolved(o)),
        Some(w) => check_limits(scene, w, out_dir.is_some()).and_then(|()| match out_dir {
            Some(d) => Recorders::open(d, o, w).map(Some),
            None => Ok(None),
        }),
    };
    let unready = crate::dist::first_unready(&mut comm, ready.is_ok());
    let rec = ready?;
    if let Some(r) = unready {
        return Err(DembondError::Other(format!(
            "rank {}: rank {r} could not start the run (rank 0's world or outputs)",
            comm.rank()
        )));
    }
    // What the others read of rank 0's world and scene: the bonds it starts with and
    // the particles its outputs record (its groups resolved on its world).
    let head = world
        .as_ref()
        .filter(|_| rank0)
        .map(|w| (w.bonds().len(), o.particles.clone()));
    let (bonds_initial, recorded) = crate::dist::share(&mut comm, head)?;
    let followed;
    let scene = if rank0 {
        scene
    } else {
        let mut s = scene.clone();
        s.outputs.particles = recorded;
        s.outputs.groups.clear();
        followed = s;
        &followed
    };
    let d = crate::dist::DistWorld::from_root(Ok(world), comm, opts)?;
    run_on(scene, SplitScene { world: d }, rec, bonds_initial, hooks)
}

/// What a scene's loop steps: one world, or a world split over ranks.
trait SceneWorld {
    fn step(&mut self) -> Result<()>;
    /// This rank's world: its step, time and time step are every rank's.
    fn here(&self) -> &World;
    /// A record's reading on rank 0 (`None` on the others). Collective when split.
    fn reading(&mut self, o: &Outputs) -> Result<Option<SceneReading>>;
    /// Rank 0's `value` on every rank. Collective when split.
    fn agree(&mut self, value: bool) -> bool;
    /// Bonds broken in the whole world. Collective when split, as are the next two.
    fn bonds_broken(&mut self) -> usize;
    /// The whole world's kinetic energy (J), summed in its particle order.
    fn kinetic_energy_j(&mut self) -> f64;
    /// The whole world's largest bond stress ratio ([`max_bond_stress_ratio`]).
    fn max_bond_stress_ratio(&mut self) -> f64;
    fn particles(&self) -> usize;
    fn stage_seconds(&self) -> StageSeconds;
    /// This rank's pair-list updates since the start (a split rank's over every part
    /// it has had).
    fn pair_list_updates(&self) -> PairListUpdates;
    /// Every rank's pair-list updates added up (each rank rebuilds its own lists).
    /// Collective.
    fn pair_list_updates_over_ranks(&mut self) -> PairListUpdates {
        self.pair_list_updates()
    }
    /// Each rank's load (empty for one world). Collective when split.
    fn balance(&mut self) -> Vec<crate::dist::RankLoad> {
        Vec::new()
    }
    /// This rank's piece of a frame, this rank and the number of ranks, where the
    /// world is split (`None` for one world, drawn whole). Collective when split.
    fn frame_piece(&mut self) -> Result<Option<(crate::dist::FramePiece, usize, usize)>> {
        Ok(None)
    }
    /// Rank 0's `dir` on every rank (collective when split).
    fn share_dir(&mut self, dir: Option<PathBuf>) -> Result<Option<PathBuf>> {
        Ok(dir)
    }
    /// The first rank (in rank order) whose `ok` is false, on every rank (collective
    /// when split).
    fn first_failed(&mut self, ok: bool) -> Option<usize> {
        (!ok).then_some(0)
    }
    /// What the whole world's measures at the end are read through (the world itself,
    /// or the split world's reductions over the ranks).
    type Whole: Reductions;
    /// [`SceneWorld::Whole`].
    fn reductions(&mut self) -> &mut Self::Whole;
    /// The world at the end: the whole world for one world, this rank's part when
    /// split (no gather: the report reads [`SceneEnd`]).
    fn into_world(self) -> Result<World>;
}

impl SceneWorld for World {
    fn step(&mut self) -> Result<()> {
        World::step(self)
    }
    fn here(&self) -> &World {
        self
    }
    fn reading(&mut self, o: &Outputs) -> Result<Option<SceneReading>> {
        Ok(Some(reading_of(self, o)))
    }
    fn agree(&mut self, value: bool) -> bool {
        value
    }
    fn bonds_broken(&mut self) -> usize {
        self.bonds().broken.len()
    }
    fn kinetic_energy_j(&mut self) -> f64 {
        self.particle_energies().kinetic_j()
    }
    fn max_bond_stress_ratio(&mut self) -> f64 {
        max_bond_stress_ratio(self)
    }
    fn particles(&self) -> usize {
        self.len()
    }
    fn stage_seconds(&self) -> StageSeconds {
        self.timers().seconds()
    }
    fn pair_list_updates(&self) -> PairListUpdates {
        World::pair_list_updates(self)
    }
    type Whole = World;
    fn reductions(&mut self) -> &mut World {
        self
    }
    fn into_world(self) -> Result<World> {
        Ok(self)
    }
}

/// A split world: no rank holds the whole world.
struct SplitScene<C: crate::dist::Comm> {
    world: crate::dist::DistWorld<C>,
}

impl<C: crate::dist::Comm> SceneWorld for SplitScene<C> {
    fn step(&mut self) -> Result<()> {
        self.world.step()
    }
    fn here(&self) -> &World {
        self.world.local()
    }
    fn reading(&mut self, o: &Outputs) -> Result<Option<SceneReading>> {
        split_reading_of(&mut self.world, o)
    }
    fn agree(&mut self, value: bool) -> bool {
        self.world.agree(value)
    }
    fn bonds_broken(&mut self) -> usize {
        self.world.bonds_broken()
    }
    fn kinetic_energy_j(&mut self) -> f64 {
        self.world.kinetic_energy_j()
    }
    fn max_bond_stress_ratio(&mut self) -> f64 {
        self.world.max_bond_stress_ratio()
    }
    fn particles(&self) -> usize {
        self.world.global_len()
    }
    fn stage_seconds(&self) -> StageSeconds {
        self.world.stage_seconds()
    }
    fn pair_list_updates(&self) -> PairListUpdates {
        self.world.pair_list_updates()
    }
    fn pair_list_updates_over_ranks(&mut self) -> PairListUpdates {
        self.world.pair_list_updates_over_ranks()
    }
    fn balance(&mut self) -> Vec<crate::dist::RankLoad> {
        self.world.balance()
    }
    fn frame_piece(&mut self) -> Result<Option<(crate::dist::FramePiece, usize, usize)>> {
        let piece = self.world.frame_piece()?;
        Ok(Some((piece, self.world.rank(), self.world.size())))
    }
    fn share_dir(&mut self, dir: Option<PathBuf>) -> Result<Option<PathBuf>> {
        let mine = (self.world.rank() == 0).then(|| dir.map(crate::dist::SharedPath));
        Ok(crate::dist::share(self.world.comm(), mine)?.map(|p| p.0))
    }
    fn first_failed(&mut self, ok: bool) -> Option<usize> {
        crate::dist::first_unready(self.world.comm(), ok)
    }
    type Whole = crate::dist::DistWorld<C>;
    fn reductions(&mut self) -> &mut crate::dist::DistWorld<C> {
        &mut self.world
    }
    fn into_world(self) -> Result<World> {
        Ok(self.world.into_local())
    }
}

/// The step loop of a scene on `w`, recording into `rec` (rank 0's, when split).
fn run_on<W: SceneWorld>(
    scene: &Scene,
    mut w: W,
    mut rec: Option<Recorders>,
    bonds_initial: usize,
    mut hooks: RunHooks<'_>,
) -> Result<SceneRun> {
    let o = &scene.outputs;
    let st = &scene.stop;
    // Rank 0 records; every rank reads with it.
    let recording = w.agree(rec.is_some());
    if recording {
        if let Some(reading) = w.reading(o)?
            && let Some(r) = &mut rec
        {
            r.record(&reading)?;
        }
        if o.vtk_every_steps.is_some() {
            scene_frame(&mut w, &mut rec)?;
        }
    }
    let t0 = Instant::now();
    let mut last_progress = t0;
    let step0 = w.here().state().step;
    let reason = loop {
        // Every rank reads the same measures, so every rank stops alike.
        let reason = should_stop(&mut w, st);
        if let Some(reason) = reason {
            break reason;
        }
        if w.agree(hooks.stop.is_some_and(|s| s.requested())) {
            break "interrupted".to_string();
        }
        if w.here().state().step.is_multiple_of(64)
            && w.agree(hooks.progress.is_some() && last_progress.elapsed().as_secs_f64() >= 2.0)
        {
            last_progress = Instant::now();
            let particles = w.particles();
            let kinetic_energy_j = w.kinetic_energy_j();
            if let Some(f) = hooks.progress.as_mut() {
                let here = w.here();
                let done = (here.state().step - step0) as f64 * particles as f64;
                f(&Progress {
                    step: here.state().step,
                    time_s: here.state().time_s,
                    fraction: fraction_done(here, st),
                    kinetic_energy_j,
                    particle_steps_per_s: done / t0.elapsed().as_secs_f64().max(1e-9),
                });
            }
        }
        w.step()?;
        if recording {
            let k = w.here().state().step;
            let frame = o.vtk_every_steps.is_some_and(|v| k.is_multiple_of(v));
            if k.is_multiple_of(o.every_steps)
                && let Some(reading) = w.reading(o)?
                && let Some(r) = &mut rec
            {
                r.record(&reading)?;
            }
            if frame {
                scene_frame(&mut w, &mut rec)?;
            }
        }
    };
    let pair_list_updates = w.pair_list_updates_over_ranks();
    let ranks = w.balance();
    let here = w.here();
    let loop_diag = LoopDiagnostics {
        wall_s: t0.elapsed().as_secs_f64(),
        stage_wall_s: w.stage_seconds(),
        counters: *here.counters(),
        pair_list_updates,
        time_step_rule: here.time_step_rule().to_string(),
        pair_source: here.pair_source(),
    };
    // The last record and frame, where the last step wrote none, as the loop writes
    // them (split: from the owners and in pieces, no gather).
    if recording {
        let k = w.here().state().step;
        if !k.is_multiple_of(o.every_steps)
            && let Some(reading) = w.reading(o)?
            && let Some(r) = &mut rec
        {
            r.record(&reading)?;
        }
        if o.vtk_every_steps.is_some_and(|v| !k.is_multiple_of(v)) {
            scene_frame(&mut w, &mut rec)?;
        }
    }
    // The whole world's measures, on every rank, without a gather.
    let end = SceneEnd::read(&mut w)?;
    let mut report = report_of(scene, &end, reason, bonds_initial, loop_diag);
    if let Some(rc) = &mut rec {
        report.ranks = ranks;
        rc.finish()?;
        report.files = rc.files.clone();
        if o.summary {
            let p = rc.dir.join("summary.json");
            report.files.push(p.clone());
            write_json(&p, &report).map_err(io("summary.json"))?;
        }
    }
    let world = w.into_world()?;
    Ok(SceneRun { report, world })
}

/// What the step loop measured of itself, on this rank.
#[derive(Clone)]
struct LoopDiagnostics {
    wall_s: f64,
    stage_wall_s: StageSeconds,
    counters: PassCounters,
    pair_list_updates: PairListUpdates,
    time_step_rule: String,
    pair_source: crate::engine::pairs::PairSourceKind,
}

/// What a scene's report reads of the whole world at the end ([`SceneEnd::read`]):
/// on every rank, the same bits for one world and for any number of ranks.
struct SceneEnd {
    steps: u64,
    time_s: f64,
    dt_s: f64,
    critical: CriticalStep,
    particles: usize,
    bonds_intact: usize,
    broken: (usize, usize),
    max_bond_stress_ratio: f64,
    energies: Energies,
    plates: Vec<PlateReport>,
    touching_contacts: usize,
    touching_plate_contacts: usize,
    centre_of_mass_m: [f64; 3],
    contact_steps: crate::engine::contact::ContactStepsReport,
    warnings: Vec<String>,
}

impl SceneEnd {
    /// Reads it: counts, maxima and exact sums over the ranks, each rank counting the
    /// particles it owns and the contacts whose first particle it owns. Collective
    /// when split.
    fn read<W: SceneWorld>(w: &mut W) -> Result<SceneEnd> {
        let max_bond_stress_ratio = w.max_bond_stress_ratio();
        let r = w.reductions();
        let owned = r.owned_mask();
        let here = r.here();
        let mine = [
            touching_contacts_of(here, |i| owned[i]) as u64,
            touching_plate_contacts_of(here, |i| owned[i]) as u64,
        ];
        let sums = centre_of_mass_sums(here, |k| owned[k]);
        let (steps, time_s, dt_s) = (here.state().step, here.state().time_s, here.dt());
        let plates = here
            .plates()
            .iter()
            .map(|p| PlateReport {
                name: p.name.clone(),
                reaction_n: p.reaction.into(),
                displacement_m: p.displacement.into(),
            })
            .collect();
        let touching = r.sum_counts(&mine);
        let mut com = [0.0; 4];
        for (c, s) in com.iter_mut().zip(&sums) {
            *c = r.sum_exact(s)?;
        }
        Ok(SceneEnd {
            steps,
            time_s,
            dt_s,
            critical: r.critical_step(),
            particles: r.whole_len(),
            bonds_intact: r.intact_bonds(),
            broken: r.broken_by_mode(),
            max_bond_stress_ratio,
            energies: r.energies_over_ranks(),
            plates,
            touching_contacts: touching[0] as usize,
            touching_plate_contacts: touching[1] as usize,
            centre_of_mass_m: centre_of_mass_from(com),
            contact_steps: r.ended_contacts().report(),
            warnings: r.warnings_over_ranks(),
        })
    }
}

/// The report of the whole world's `end` with the loop's diagnostics `d` (this
/// rank's).
fn report_of(
    scene: &Scene,
    end: &SceneEnd,
    stop_reason: String,
    bonds_initial: usize,
    d: LoopDiagnostics,
) -> SceneReport {
    SceneReport {
        name: scene.name.clone(),
        stop_reason,
        warnings: end.warnings.clone(),
        contact_steps: end.contact_steps,
        time_step_rule: d.time_step_rule,
        steps: end.steps,
        time_s: end.time_s,
        dt_s: end.dt_s,
        critical_dt_s: end.critical.critical_s,
        critical_limit: end.critical.limit.clone(),
        particles: end.particles,
        bonds_initial,
        bonds_intact: end.bonds_intact,
        bonds_broken_tension: end.broken.0,
        bonds_broken_shear: end.broken.1,
        max_bond_stress_ratio: end.max_bond_stress_ratio,
        energies: end.energies,
        counters: d.counters,
        plates: end.plates.clone(),
        wall_s: d.wall_s,
        stage_wall_s: d.stage_wall_s,
        pair_list_updates: d.pair_list_updates,
        pair_source: d.pair_source,
        ranks: Vec::new(),
        touching_contacts: end.touching_contacts,
        touching_plate_contacts: end.touching_plate_contacts,
        centre_of_mass_m: end.centre_of_mass_m,
        files: Vec::new(),
    }
}
