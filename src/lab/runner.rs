//! What a laboratory test steps: one [`World`], or a world split over ranks
//! ([`SplitRunner`] over a [`DistWorld`]). The test's loop asks for the whole world
//! only at the end (a record gathers what it reads; a frame and a checkpoint are
//! written by every rank, its part), and takes its decisions from rank
//! 0, so every rank runs the same steps and only rank 0 writes the other outputs. Not
//! here: the tests.

use crate::dist::{Comm, DistWorld, FramePiece, Reductions, SharedPath};
use crate::engine::plates::{Plate, PlateMotion};
use crate::engine::world::{StageSeconds, World};
use crate::error::{DembondError, Result};
use crate::lab::measure::LateralGauge;
use crate::lab::membrane::Membrane;
use serde::{Serialize, de::DeserializeOwned};
use std::path::PathBuf;

/// A checkpoint that is due: where it goes, the kind of run that writes it and the
/// driver's state that goes with the world (encoded by
/// [`crate::engine::checkpoint::encode_extra`]).
#[derive(Clone, Debug)]
pub struct CheckpointFile {
    /// The checkpoint's path (a split run's manifest, its parts beside it).
    pub path: PathBuf,
    /// The checkpoint's kind ([`crate::engine::checkpoint`]).
    pub kind: &'static str,
    /// The driver's state, encoded.
    pub extra: Vec<u8>,
}

/// What a record of a test reads of the whole world, on the rank that records.
#[derive(Clone, Debug)]
pub struct Reading {
    /// Simulated time (s).
    pub time_s: f64,
    /// The plates (reactions summed over every rank).
    pub plates: Vec<Plate>,
    /// The gauge's strains ([`LateralGauge::strains`]).
    pub strains: (f64, f64, f64),
    /// Bonds broken so far, (tension, shear).
    pub broken: (usize, usize),
    /// Kinetic energy (J), summed in the world's particle order.
    pub kinetic_j: f64,
    /// Work of the plates on the particles since the start (J).
    pub plate_work_j: f64,
}

impl Reading {
    /// The reading of a whole world.
    pub fn of(w: &World, gauge: &LateralGauge) -> Self {
        Reading {
            time_s: w.state().time_s,
            plates: w.plates().to_vec(),
            strains: gauge.strains(&w.state().position),
            broken: w.bonds().broken_counts(),
            kinetic_j: w.particle_energies().kinetic_j(),
            plate_work_j: w.plate_work_j(),
        }
    }
}

/// A world a test can step, measure and stop.
pub trait Runner {
    /// One step (collective when split).
    fn step(&mut self) -> Result<()>;
    /// `n` steps with nothing read between them (collective when split: a split
    /// world overlaps each step's ghost update with the next step's passes).
    fn run(&mut self, n: u64) -> Result<()> {
        for _ in 0..n {
            self.step()?;
        }
        Ok(())
    }
    /// The particles of the whole world, for a record (positions, velocities,
    /// plates, broken bonds: no bonds or contacts when split); `None` on the ranks
    /// that do not hold it. Collective when split.
    fn measured(&mut self) -> Result<Option<&World>>;
    /// What a record reads with `gauge` (`compact`: the same gauge over its own
    /// particles, [`LateralGauge::compact`]): on the rank that records (`None` on the
    /// others). Split, it gathers the gauge's particles, each particle's kinetic
    /// energy terms and a few counts, not the world. Collective when split.
    fn read(&mut self, gauge: &LateralGauge, compact: &LateralGauge) -> Result<Option<Reading>>;
    /// The whole world where this process holds it (one world); `None` when split,
    /// where no rank holds it.
    fn held(&self) -> Option<&World>;
    /// Intact bonds in the whole world, on every rank (the particles of
    /// [`Runner::measured`] carry no bonds). Collective when split.
    fn bonds_intact(&mut self) -> usize {
        self.reductions().intact_bonds()
    }
    /// Every rank's load (empty for one world). Collective when split.
    fn balance(&mut self) -> Vec<crate::dist::RankLoad>;
    /// The plates (the same on every rank).
    fn plates(&self) -> &[Plate];
    /// Sets plate `k`'s motion (on every rank alike when split).
    fn set_plate_motion(&mut self, k: usize, motion: PlateMotion);
    /// The time step (s).
    fn dt(&self) -> f64;
    /// Particles in the whole world.
    fn particles(&self) -> usize;
    /// Sets the membrane `m`'s forces for the current state, as the triaxial test's
    /// loads (collective when split); `cells` is scratch space kept between calls.
    fn apply_membrane(&mut self, m: &Membrane, cells: &mut Vec<(f64, u32)>);
    /// Rank 0's `value` on every rank (`None` on the others; collective when split).
    fn share<T: Serialize + DeserializeOwned>(&mut self, value: Option<T>) -> Result<T>;
    /// Rank 0's `decision`, on every rank (collective when split).
    fn agree(&mut self, decision: bool) -> bool;
    /// Wall time per stage of this rank's world since the run started.
    fn stage_seconds(&mut self) -> StageSeconds;
    /// Writes a checkpoint of the whole world as rank 0's `file` says (nothing where
    /// it is `None`; the other ranks' `file` is not read). Split, no rank gathers the
    /// world: each writes its own part ([`DistWorld::save_checkpoint`]). Collective
    /// when split.
    fn save_checkpoint(&mut self, file: Option<CheckpointFile>) -> Result<()>;
    /// This rank's world: the whole world for one process, this rank's part when split.
    fn here(&self) -> &World;
    /// This rank's piece of a frame (over [`Runner::here`]'s rows), this rank and the
    /// number of ranks, where the run is split (`None` for one world, whose frames are drawn whole from
    /// [`Runner::whole`]). Collective when split.
    fn frame_piece(&mut self) -> Result<Option<SplitPiece>> {
        Ok(None)
    }
    /// The first rank (in rank order) whose `ok` is false, on every rank (collective
    /// when split).
    fn first_failed(&mut self, ok: bool) -> Option<usize> {
        (!ok).then_some(0)
    }
    /// What the whole world's measures at the end are read through (the world
    /// itself for one process, the split world's reductions over the ranks).
    type Whole: Reductions;
    /// [`Runner::Whole`].
    fn reductions(&mut self) -> &mut Self::Whole;
    /// The world at the end: the whole world for one process, this rank's part when
    /// split (no gather: the summary and the pictures read
    /// [`crate::lab::end_of_run::EndOfRun`]).
    fn into_world(self) -> Result<World>;
}

/// What a rank of a split run draws of a frame ([`Runner::frame_piece`]).
pub struct SplitPiece {
    /// The piece, over [`Runner::here`]'s rows.
    pub piece: FramePiece,
    /// This rank.
    pub rank: usize,
    /// The number of ranks.
    pub ranks: usize,
}

impl Runner for World {
    fn step(&mut self) -> Result<()> {
        World::step(self)
    }
    fn here(&self) -> &World {
        self
    }
    fn measured(&mut self) -> Result<Option<&World>> {
        Ok(Some(self))
    }
    fn read(&mut self, gauge: &LateralGauge, _: &LateralGauge) -> Result<Option<Reading>> {
        Ok(Some(Reading::of(self, gauge)))
    }
    fn held(&self) -> Option<&World> {
        Some(self)
    }
    fn balance(&mut self) -> Vec<crate::dist::RankLoad> {
        Vec::new()
    }
    fn plates(&self) -> &[Plate] {
        World::plates(self)
    }
    fn set_plate_motion(&mut self, k: usize, motion: PlateMotion) {
        World::set_plate_motion(self, k, motion)
    }
    fn dt(&self) -> f64 {
        World::dt(self)
    }
    fn particles(&self) -> usize {
        self.len()
    }
    fn apply_membrane(&mut self, m: &Membrane, cells: &mut Vec<(f64, u32)>) {
        crate::lab::cylinder::apply_membrane(self, m, cells)
    }
    fn share<T: Serialize + DeserializeOwned>(&mut self, value: Option<T>) -> Result<T> {
        value.ok_or_else(|| DembondError::Other("one world shares nothing".into()))
    }
    fn agree(&mut self, decision: bool) -> bool {
        decision
    }
    fn stage_seconds(&mut self) -> StageSeconds {
        self.timers().seconds()
    }
    fn save_checkpoint(&mut self, file: Option<CheckpointFile>) -> Result<()> {
        match file {
            Some(f) => crate::engine::checkpoint::save_encoded(&f.path, self, f.kind, &f.extra),
            None => Ok(()),
        }
    }
    type Whole = World;
    fn reductions(&mut self) -> &mut World {
        self
    }
    fn into_world(self) -> Result<World> {
        Ok(self)
    }
}

/// A world split over the ranks of `C`: no rank holds the whole world.
pub struct SplitRunner<C: Comm> {
    world: DistWorld<C>,
    /// The step of the last particles-only gather (on every rank) and, on rank 0,
    /// its world.
    measured_at: Option<u64>,
    measured: Option<World>,
}

impl<C: Comm> SplitRunner<C> {
    /// Runs `world`.
    pub fn new(world: DistWorld<C>) -> Self {
        SplitRunner {
            world,
            measured_at: None,
            measured: None,
        }
    }

    /// The split world.
    pub fn split(&mut self) -> &mut DistWorld<C> {
        &mut self.world
    }
}

impl<C: Comm> Runner for SplitRunner<C> {
    fn step(&mut self) -> Result<()> {
        self.world.step()
    }
    fn run(&mut self, n: u64) -> Result<()> {
        self.world.run(n)
    }
    fn measured(&mut self) -> Result<Option<&World>> {
        let step = self.world.local().state().step;
        if self.measured_at != Some(step) {
            self.measured = self.world.gather_particles()?;
            self.measured_at = Some(step);
        }
        Ok(self.measured.as_ref())
    }
    fn read(&mut self, gauge: &LateralGauge, compact: &LateralGauge) -> Result<Option<Reading>> {
        let broken = self.world.broken_counts();
        let kinetic_j = self.world.kinetic_energy_j();
        let positions = self.world.positions_of(&gauge.particles())?;
        let local = self.world.local();
        Ok(positions.map(|x| Reading {
            time_s: local.state().time_s,
            plates: local.plates().to_vec(),
            strains: compact.strains(&x),
            broken,
            kinetic_j,
            plate_work_j: local.plate_work_j(),
        }))
    }
    fn held(&self) -> Option<&World> {
        None
    }
    fn balance(&mut self) -> Vec<crate::dist::RankLoad> {
        self.world.balance()
    }
    fn plates(&self) -> &[Plate] {
        self.world.plates()
    }
    fn set_plate_motion(&mut self, k: usize, motion: PlateMotion) {
        self.world.local_mut().set_plate_motion(k, motion)
    }
    fn dt(&self) -> f64 {
        self.world.local().dt()
    }
    fn particles(&self) -> usize {
        self.world.global_len()
    }
    fn apply_membrane(&mut self, m: &Membrane, cells: &mut Vec<(f64, u32)>) {
        let w = self.world.local_mut();
        let (zb, zt) = (
            crate::lab::cylinder::bottom_face_z(w),
            crate::lab::cylinder::top_face_z(w),
        );
        let (force, torque) = w.take_external_loads();
        let mut force = force.unwrap_or_else(|| vec![Default::default(); w.len()]);
        force.resize(w.len(), Default::default());
        m.apply_split(&mut self.world, zb, zt, &mut force, cells);
        self.world
            .local_mut()
            .set_external_loads(Some(force), torque);
    }
    fn share<T: Serialize + DeserializeOwned>(&mut self, value: Option<T>) -> Result<T> {
        crate::dist::share(self.world.comm(), value)
    }
    fn agree(&mut self, decision: bool) -> bool {
        self.world.agree(decision)
    }
    fn stage_seconds(&mut self) -> StageSeconds {
        self.world.stage_seconds()
    }
    fn save_checkpoint(&mut self, file: Option<CheckpointFile>) -> Result<()> {
        let rank0 = self.world.rank() == 0;
        let path: Option<SharedPath> =
            self.share(rank0.then(|| file.as_ref().map(|f| SharedPath(f.path.clone()))))?;
        let Some(SharedPath(path)) = path else {
            return Ok(());
        };
        let (kind, extra) = file.map_or(("", Vec::new()), |f| (f.kind, f.extra));
        self.world.save_checkpoint(&path, kind, &extra)
    }
    fn here(&self) -> &World {
        self.world.local()
    }
    fn frame_piece(&mut self) -> Result<Option<SplitPiece>> {
        Ok(Some(SplitPiece {
            piece: self.world.frame_piece()?,
            rank: self.world.rank(),
            ranks: self.world.size(),
        }))
    }
    fn first_failed(&mut self, ok: bool) -> Option<usize> {
        crate::dist::first_unready(self.world.comm(), ok)
    }
    type Whole = DistWorld<C>;
    fn reductions(&mut self) -> &mut DistWorld<C> {
        &mut self.world
    }
    fn into_world(self) -> Result<World> {
        // No gather: what the end of a run reads of the whole world, it reads
        // without one ([`crate::lab::end_of_run`]).
        Ok(self.world.into_local())
    }
}
