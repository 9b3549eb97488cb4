//! A world split over ranks (MPI processes, or threads for the tests): spatial domain
//! decomposition in slabs along one axis or in boxes by recursive bisection
//! ([`Layout`], `bisect`), ghost particles, migration, and the same bits as one
//! [`World`] on any number of ranks. Not here: the transport ([`comm`], `mpi`) and
//! the record formats (`parts`).
//!
//! ## The design, and why it gives the same bits
//!
//! Each rank runs an ordinary [`World`] (its own rapier pair source, its own rayon
//! threads, the same kernels) over the particles it *owns* (those whose position
//! lies in its slab, or box, when the decomposition was made) and *ghosts*:
//! every particle within `2 r_max + s_d` of it (`s_d` the decomposition skin)
//! and every bond partner of an owned particle. Particles keep their global order
//! (a rank's particles are sorted by global index), bonds theirs (each carries its
//! place in the global bond order), and every contact pair that touches is sent with
//! its history to each rank that owns one of its particles.
//!
//! What a particle's force is made of is then the same as on one rank, in the same
//! order: the gather sums a particle's bonds in bond order and its touching contacts
//! in pair order (pairs sorted by index), and a rank's lists are the global lists
//! restricted to its particles, in the same relative order. A pair's result is a
//! function of its two particles' state and its own history, all exact copies; a
//! bond or contact across a slab boundary is computed by both ranks, with the same
//! bits, so both know its failure at the same step without a message; the failure is
//! logged once, by the rank that owns the bond's first particle. Candidate lists
//! differ from one rank's only in pairs that do not touch, whose history is zero and
//! which the gather skips (the argument of [`World`]'s partial refresh).
//!
//! Per step: the plate reactions are summed over every rank's owned touching plate
//! contacts, sorted by particle (the order of one rank's sum); after the integration
//! each owner sends its particles' new position, velocity, spin and orientation to
//! the ranks holding them as ghosts — point to point, with those neighbours only —
//! and every rank all-gathers a header of 33 bytes: whether it failed, the largest
//! drift since the decomposition and its energy-check terms
//! ([`DistWorld::post_update`], [`Comm::post_with_header`]). Where no plate's motion
//! reads its reaction (no servo), the plate entries travel with the ghost update (the
//! header gives their length; they are all-gathered at its completion where any rank
//! has some) and the reactions
//! and the plate work are finished after the ghost update, with the step's own
//! arithmetic: one synchronisation a step. A servo needs its reaction inside the
//! step: the plate sum is then an all-gather of its own there. While every rank is
//! every other's neighbour (two ranks), header, plate entries and ghosts are one
//! message to each ([`Comm::post_any_len`]). Ghosts are neither gathered nor integrated
//! (their force would be incomplete): their state is what their owners last sent.
//!
//! Within [`DistWorld::run`] that update overlaps the computing (no servo): step n
//! posts its update without waiting ([`Comm::post_any_len`]; where not every rank is
//! every other's neighbour, [`Comm::post_with_header`]: the header, with the plate
//! entries' length, in a non-blocking all-gather, the ghosts to the neighbours; the
//! completion all-gathers the plate entries, where there are any); step
//! n + 1 computes the bonds and sphere pairs that name no ghost, completes the update
//! (the ghosts' state written), then computes the rest ([`PassHalves`]: each pair
//! writes its own slot, so the halves give the bits of whole passes). The header's
//! decisions are then a step late, and the lists are kept valid with a margin
//! ([`OVERLAP_MARGIN`]; [`DistWorld::step_overlapped`] says how). A rank then waits
//! only where another is late by more than the first half of a step.
//! When a particle has drifted more than `s_d / 2` from where it was at the
//! decomposition, a contact with a particle outside a rank's ghosts becomes possible,
//! and every rank redistributes: new slab cuts at equal particle counts (a histogram
//! of the positions, summed in rank order), each particle sent by its owner to its
//! new owner and to the ranks it is a ghost for, each bond and touching contact sent
//! by the owner of its first particle to the new owners of both. The cuts are
//! recomputed at every redistribution, which is the rebalance.
//!
//! The time step is fixed after the build and the pair lists' updates do not change
//! bits, so a rank's own rebuild decisions need no agreement. The critical step each
//! rank re-estimates at its rebuilds is its part's (a diagnostic); the reports give
//! the lowest over the ranks ([`DistWorld::critical`]), its particle numbered as the
//! whole world numbers it. Each part counts the ended contacts whose first particle
//! it owns, so their durations add up over the ranks to one world's
//! ([`DistWorld::contact_durations`]).
//!
//! The energy-growth check runs on sums over every rank: each part counts the
//! particles it owns and the bonds and contacts whose first particle it owns; the
//! terms travel in the ghost update's header and are summed in rank order, so every
//! rank decides alike (the parts' own checks are off).
//!
//! The cuts put equal work in each region, a particle weighing `PARTICLE_WEIGHT`
//! bond or contact ends, and once the ranks' speeds are measured, work in proportion
//! to them (the rebalance past [`REBALANCE_THRESHOLD`]).
//!
//! Checkpoints are written without a gather ([`DistWorld::save_checkpoint`]): each
//! rank writes its own records to a part file, rank 0 a manifest, and
//! [`load_checkpoint`] puts them together for any number of ranks.
//!
//! Frames are written without a gather too: each rank draws its piece
//! ([`DistWorld::frame_piece`], [`frame`]).
//!
//! A redistribution's parts go point to point to the ranks they are for
//! ([`send_parts`]), not in an all-to-all.
//!
//! The end of a run reads what its summary, pictures or report need without a
//! gather either ([`end`]: the whole failure log, rows to rank 0, counts and exact
//! sums over the ranks).
//!
//! A fresh start holds the whole world on rank 0 alone ([`DistWorld::from_root`]): it
//! builds the world and hands each rank its part, so the others never hold it; a
//! split checkpoint resumes with no rank holding it ([`load_split_with`]).
//!
//! Left out so far: a fresh start in which no rank holds the whole world (each rank
//! making its own region: the packing's share, its bonds with their places in the
//! global order, and a distributed critical-step estimate).

pub(crate) mod bisect;
pub mod comm;
pub mod end;
pub mod frame;
#[cfg(feature = "mpi")]
pub mod mpi;
pub(crate) mod parts;

pub use comm::{Comm, SingleRank, ThreadComm};
pub use end::Reductions;
pub use frame::FramePiece;

use crate::engine::bond::failure_point;
use crate::engine::checkpoint;
use crate::engine::contact::{ContactDurations, PlateContactStore};
use crate::engine::pairs::PairSourceKind;
use crate::engine::plates::{Plate, PlateMotion};
use crate::engine::sanity::Allow;
use crate::engine::state::Vec3;
use crate::engine::timestep::CriticalStep;
use crate::engine::world::step::{PassHalves, StepHook};
use crate::engine::world::{
    Energies, EnergySums, PairForces, PairListUpdates, ParticleRow, RunSettings, StageTimers,
    World, WorldData,
};
use crate::error::{DembondError, Problem, Result};
use comm::{Posted, Reader, Writer};
use parts::{BondRecord, FailureRecord, PairRecord, Part, ParticleRecord};
use serde::Serialize;
use std::collections::HashMap;
use std::path::Path;
use std::time::{Duration, Instant};

/// How a world is split.
#[derive(Clone, Debug, PartialEq)]
pub struct DistOptions {
    /// The axis the slabs are cut along (0 x, 1 y, 2 z; default 2, a cylinder's
    /// loading axis: the cut through its cross-section is the smallest).
    pub axis: usize,
    /// The decomposition skin s_d (m): how far a particle may drift before the
    /// particles are redistributed; ghosts reach `2 r_max + s_d` past a slab. `None`:
    /// [`default_decomposition_skin_m`].
    pub decomposition_skin_m: Option<f64>,
    /// How the space is cut between the ranks.
    pub layout: Layout,
    /// Whether [`DistWorld::run`] overlaps each step's ghost update with the next
    /// step's bonds and contacts that need no ghost (default true; the same bits
    /// either way).
    pub overlap: bool,
}

impl Default for DistOptions {
    fn default() -> Self {
        DistOptions {
            axis: 2,
            decomposition_skin_m: None,
            layout: Layout::Slabs,
            overlap: true,
        }
    }
}

/// How a split world's space is cut between its ranks. Either gives the same bits
/// (the module's design); they differ in the ghosts each rank holds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum Layout {
    /// Slabs across the axis (z, the loading axis, by default): the fewest ghosts for
    /// a few ranks on a specimen cut across its length.
    #[default]
    Slabs,
    /// Recursive coordinate bisection: boxes, each cut across its longest side, for
    /// more ranks than slabs thicker than the ghost reach allow.
    Bisection,
}

/// Where each rank's particles are: slab cuts along the axis, or a bisection tree.
#[derive(Clone, Debug)]
enum Placement {
    Slabs(Vec<f64>),
    Tree(bisect::Tree),
}

/// The slab of `cuts` (ascending) that holds `z`: a point on a cut belongs to the slab
/// above it.
fn slab_of(cuts: &[f64], z: f64) -> u32 {
    cuts.partition_point(|&c| c <= z) as u32
}

impl Placement {
    /// The rank that owns a particle at `x`.
    fn owner(&self, x: &Vec3, axis: usize) -> u32 {
        match self {
            Placement::Slabs(cuts) => slab_of(cuts, x[axis]),
            Placement::Tree(t) => t.owner(x),
        }
    }

    /// The ranks whose region comes within `g` of `x` (the owner among them),
    /// ascending, into `out`.
    fn ranks_near(&self, x: &Vec3, g: f64, axis: usize, out: &mut Vec<u32>) {
        match self {
            Placement::Slabs(cuts) => {
                out.extend(slab_of(cuts, x[axis] - g)..=slab_of(cuts, x[axis] + g));
            }
            Placement::Tree(t) => t.ranks_near(x, g, out),
        }
    }

    /// Rank `r`'s extent along `axis`.
    fn extent(&self, r: usize, axis: usize) -> [f64; 2] {
        match self {
            Placement::Slabs(cuts) => [
                if r == 0 {
                    f64::NEG_INFINITY
                } else {
                    cuts[r - 1]
                },
                cuts.get(r).copied().unwrap_or(f64::INFINITY),
            ],
            Placement::Tree(t) => {
                let (lo, hi) = t.rank_box(r as u32);
                [lo[axis], hi[axis]]
            }
        }
    }
}

/// Histogram bins for the slab cuts.
const BINS: usize = 4096;

/// A particle's own work in a step against one bond end's or one candidate
/// contact end's, for the cuts.
const PARTICLE_WEIGHT: usize = 6;

/// A ghost update's header (failure flag, drift, and the sender's owned kinetic
/// energy, gravity potential and work put in, for the energy check) and bytes per
/// ghost (position, velocity, spin, orientation).
const GHOST_HEADER_BYTES: usize = 1 + 8 + 3 * 8;
const GHOST_BYTES: usize = 13 * 8;
/// A ghost's bytes without the orientation, where no particle's orientation is
/// integrated (it then never changes, and the ghost keeps the one it came with).
const GHOST_BYTES_NO_ORIENTATION: usize = 9 * 8;

/// Bytes per ghost in an update of a world that does (`orientation`) or does not
/// integrate orientations.
fn ghost_bytes(orientation: bool) -> usize {
    if orientation {
        GHOST_BYTES
    } else {
        GHOST_BYTES_NO_ORIENTATION
    }
}

/// The default decomposition skin over the largest particle radius (with at least
/// twice the Verlet skin): [`default_decomposition_skin_m`].
pub const DECOMPOSITION_SKIN_OVER_RADIUS: f64 = 0.8;

/// The decomposition skin a split world uses unless told: max(2 × Verlet skin,
/// 0.8 r_max). A redistribution builds each rank's world afresh (its pair source, its
/// critical step), which on the default cylinder over two ranks cost 2.4 s of each
/// rank's 20 s with s_d = 2 skins (0.25 mm, 43 redistributions) and 0.6 s with 1 mm
/// (8 redistributions), for 27 % more ghosts (docs/scaling.md).
pub fn default_decomposition_skin_m(world: &World) -> f64 {
    decomposition_skin_m(world.skin_m(), largest_radius_m(world))
}

/// [`default_decomposition_skin_m`] from the Verlet skin and the largest radius.
fn decomposition_skin_m(verlet_skin_m: f64, r_max_m: f64) -> f64 {
    (2.0 * verlet_skin_m).max(DECOMPOSITION_SKIN_OVER_RADIUS * r_max_m)
}

/// The largest particle radius of `world` (m); 0 with no particle.
fn largest_radius_m(world: &World) -> f64 {
    world.model().radius.iter().fold(0.0f64, |a, &r| a.max(r))
}

/// Steps between two comparisons of the ranks' compute times.
const BALANCE_CHECK_EVERY_STEPS: u64 = 2000;

/// The slowest rank's compute time over the mean above which the particles are
/// redistributed at the check, with cuts by the ranks' measured speeds.
pub const REBALANCE_THRESHOLD: f64 = 1.05;

/// One rank's load, as [`DistWorld::balance`] reports it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct RankLoad {
    /// The rank.
    pub rank: usize,
    /// Particles it owns.
    pub owned: usize,
    /// Ghosts it holds.
    pub ghosts: usize,
    /// Candidate contact pairs of its world.
    pub pairs: usize,
    /// Bonds its world holds (those across a boundary are on both sides).
    pub bonds: usize,
    /// Ranks it exchanges ghosts with each step (its neighbours: those that hold
    /// some of its particles as ghosts, or own some of its ghosts).
    #[serde(default)]
    pub ghost_peers: usize,
    /// Its worlds' pair-list updates since the start (each rank rebuilds its own
    /// lists when its own particles say so; the first rebuild of each part after a
    /// redistribution is a full one).
    #[serde(default)]
    pub pair_list_updates: PairListUpdates,
    /// Its slab along the axis (m): `[from, to)`.
    pub slab_m: [f64; 2],
    /// Wall time per stage since the start (s): its world's stages, then the
    /// exchanges and redistributions.
    pub stage_s: crate::engine::world::StageSeconds,
    /// Waiting in and packing the per-step exchanges (s).
    pub exchange_s: f64,
    /// Redistributions (s).
    pub redistribute_s: f64,
    /// Gathering the whole world or its particles onto rank 0 (s).
    pub gather_s: f64,
    /// Redistributions so far.
    pub redistributions: u64,
    /// Steps whose ghost update travelled while the next step computed
    /// ([`DistWorld::run`]).
    #[serde(default)]
    pub overlapped_steps: u64,
}

/// The options' problems, each naming its field and value.
fn check_options(opts: &DistOptions) -> Result<()> {
    let mut problems = Vec::new();
    if opts.axis > 2 {
        problems.push(Problem::new(
            "decomposition.axis",
            opts.axis.to_string(),
            "must be 0 (x), 1 (y) or 2 (z)",
        ));
    }
    if let Some(s) = opts.decomposition_skin_m {
        crate::check_positive(&mut problems, "decomposition.skin_m", s);
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(DembondError::Invalid(problems))
    }
}

/// What a split world starts from besides its first local world: the global index
/// and nominal owner of each local particle, the bonds' serials, the failures this
/// rank has logged and (rank 0) those logged before any split, the whole world's
/// particle count and the decomposition skin.
struct Start {
    ids: Vec<u32>,
    owner: Vec<u32>,
    serial: HashMap<[u32; 2], u64>,
    failures: Vec<FailureRecord>,
    prior_failures: Vec<crate::engine::bond::BondFailure>,
    n_global: usize,
    skin_d_m: f64,
}

/// What rank 0 hands the others at [`DistWorld::from_root`]: its world's data without
/// particles, bonds or contacts, what the world runs by, and the two numbers of the
/// whole that the start needs.
#[derive(Serialize, serde::Deserialize)]
struct RootStart {
    shared: WorldData,
    settings: RunSettings,
    n_global: u64,
    skin_d_m: f64,
}

/// A world split over the ranks of `C`.
pub struct DistWorld<C: Comm> {
    comm: C,
    local: World,
    opts: DistOptions,
    /// Global index of each of the local world's particles (ascending).
    ids: Vec<u32>,
    /// Rank owning each local particle.
    owner: Vec<u32>,
    /// Local indices of the ghosts, by owner, in the order the owner sends them.
    recvs: Vec<Vec<u32>>,
    /// Local indices of owned particles each rank holds as ghosts.
    sends: Vec<Vec<u32>>,
    /// Global place in the bond order of each local bond, by its global pair.
    serial: HashMap<[u32; 2], u64>,
    /// Position of each local particle at the decomposition.
    anchor: Vec<Vec3>,
    /// Where each rank's particles are, from the last redistribution.
    placement: Placement,
    /// Decomposition skin in use (m).
    skin_d_m: f64,
    /// Failures of bonds whose first particle this rank owns, since the start.
    failures: Vec<FailureRecord>,
    /// The failure log the world had when it was split (kept by rank 0).
    prior_failures: Vec<crate::engine::bond::BondFailure>,
    /// The sanity checks the world came with (the parts run without the energy
    /// check).
    sanity: crate::engine::sanity::Sanity,
    n_global: usize,
    /// Stage timers of the local worlds replaced at redistributions.
    timers_before: StageTimers,
    /// Pair-list updates of the local worlds replaced at redistributions.
    updates_before: PairListUpdates,
    exchange: Duration,
    redistribute: Duration,
    gathers: Duration,
    redistributions: u64,
    busy_at_check: f64,
    /// Time in the plate sum (waiting for the others, mostly), inside the contact
    /// stage's timer.
    plate_wait: Duration,
    /// The lowest critical step this rank's parts have seen (the whole world's at
    /// the split), its particle in global numbering.
    critical: CriticalStep,
    /// The contact durations the world had counted when it was split (each part
    /// starts from them, and counts only the contacts whose first particle it owns).
    durations_at_split: ContactDurations,
    /// Each slab's work at the last redistribution (the cuts' weights).
    slab_work: Vec<u64>,
    /// Each rank's measured speed (work per second) at the last check; empty before.
    speed: Vec<f64>,
    /// The energy-growth check over every rank (None: the world's checks allow
    /// energy growth).
    energy: Option<GlobalEnergy>,
    /// Whether every rank exchanges ghosts with every other (decided together at each
    /// redistribution): the ghost update is then one exchange with all of them, the
    /// header in each buffer; otherwise the header is all-gathered and the ghosts go
    /// to the neighbours only (overlapped: [`DistWorld::post_update`]).
    ghosts_to_all: bool,
    /// This rank's ghost update of the last step, posted and not yet completed
    /// ([`DistWorld::step_overlapped`]).
    pending: Option<Pending>,
    /// The pass halves of the local lists, and the lists' key they were made for.
    halves: Option<PassHalves>,
    halves_key: [u64; 5],
    /// The largest squared drift since the decomposition over every rank, as of the
    /// last completed update.
    drift2: f64,
    /// Whether a ghost came within the overlap's margin of the Verlet limit at the
    /// last completed update.
    ghosts_near_limit: bool,
    /// Steps whose update was completed within the next step's passes.
    overlapped_steps: u64,
}

/// How near the limits of its lists an overlapped step keeps them, as a fraction of
/// half the Verlet skin (the ghosts) and of half the decomposition skin (the
/// redistribution): the most any particle may move in one step without stopping an
/// overlapped run. A tenth: 6 µm a step on the default cylinder, whose particles move
/// about 10⁻⁹ m a step.
pub const OVERLAP_MARGIN: f64 = 0.1;

/// The granularity of the pass halves: groups of this many bond blocks, and of this
/// many sphere pairs, go whole to one half or the other (runs of whole groups keep
/// each pass's calls few and long). A group of pairs is a whole number of the contact
/// store's blocks, as a run of pairs must be.
const HALF_GROUP_BLOCKS: usize = 16;
const HALF_GROUP_PAIRS: usize = crate::engine::contact::touching::BLOCK;

/// The runs of `len` items (in groups of `group`, `needs_ghost` of each) before and
/// after the ghosts arrive, consecutive groups of one kind merged.
fn runs(
    needs_ghost: impl Iterator<Item = bool>,
    group: usize,
    len: usize,
) -> [Vec<std::ops::Range<usize>>; 2] {
    let mut out: [Vec<std::ops::Range<usize>>; 2] = [Vec::new(), Vec::new()];
    for (g, ghost) in needs_ghost.enumerate() {
        let r = g * group..((g + 1) * group).min(len);
        let half = &mut out[ghost as usize];
        match half.last_mut() {
            Some(last) if last.end == r.start => last.end = r.end,
            _ => half.push(r),
        }
    }
    out
}

/// A ghost update posted and not completed: what its completion needs, and what its
/// step left to do once the others' updates are in.
struct Pending {
    posted: Posted,
    /// The ranks whose updates come; `None` where the headers were all-gathered and
    /// say it ([`DistWorld::post_update`]).
    from: Option<Vec<usize>>,
    /// This rank's own header and plate entries (every rank's are read in rank
    /// order).
    header: Vec<u8>,
    entries: Vec<u8>,
    /// Where the step's failures start in the log (their positions need the ghosts).
    logged: usize,
    /// Each plate's displacement in the step (the plate work waits for the sum).
    plate_dx_m: Vec<Vec3>,
    plates_on: bool,
    /// Whether the headers carry the energy check's terms, and the step they are of.
    check_energy: bool,
    checked_at: crate::engine::sanity::CheckedAt,
}

/// What a completed update brought ([`complete_update`]).
struct Completed {
    peer_failed: bool,
    drift2: f64,
    sums: [f64; 3],
    plates: Vec<Vec<u8>>,
    plate_dx_m: Vec<Vec3>,
    plates_on: bool,
    check_energy: bool,
    checked_at: crate::engine::sanity::CheckedAt,
    near_limit: bool,
}

/// Completes `p`: the others' updates received, the ghosts' state written, the
/// failures logged since `p` placed, the ghosts checked against the Verlet limit.
/// `mid_step`: between the halves of a step, whose pair list must then hold for the
/// ghosts as they are (a ghost past the limit is an error naming it); otherwise the
/// list is marked out of date. Collective with the others' posts.
#[allow(clippy::too_many_arguments)]
fn complete_update<C: Comm>(
    comm: &mut C,
    p: Pending,
    recvs: &[Vec<u32>],
    ids: &[u32],
    failures: &mut [FailureRecord],
    data: &mut WorldData,
    mid_step: bool,
) -> Result<Completed> {
    let me = comm.rank() as u32;
    let turns = data.effects.orientation;
    let (headers, peers, ghosts, plates) =
        receive_update(comm, p.posted, p.from, p.header, p.entries, recvs, turns)?;
    let (peer_failed, drift2, sums) = read_headers(&headers);
    let mut c = Completed {
        peer_failed,
        drift2,
        sums,
        plates,
        plate_dx_m: p.plate_dx_m,
        plates_on: p.plates_on,
        check_energy: p.check_energy,
        checked_at: p.checked_at,
        near_limit: false,
    };
    if peer_failed {
        return Ok(c);
    }
    write_ghosts(&mut data.state, me, recvs, turns, &peers, &ghosts)?;
    let (far2, who, near_limit) = ghosts_arrived(data, recvs);
    c.near_limit = near_limit;
    let half = 0.5 * data.skin_m;
    if far2 > half * half && mid_step {
        return Err(DembondError::Other(format!(
            "rank {me}: particle {} moved {:.3e} m from its Verlet reference, past half the skin ({half:.3e} m), within one step of the last check: more than the overlapped ghost update's margin ({:.3e} m a step); run it with the overlap off (DEMBOND_OVERLAP=off)",
            ids[who as usize],
            far2.sqrt(),
            OVERLAP_MARGIN * half
        )));
    }
    place_failures(&mut failures[p.logged..], ids, data);
    Ok(c)
}

/// The ghosts `recvs` just written: the farthest from its Verlet reference (squared
/// distance, local index) and whether it came within the overlap's margin of half the
/// skin. Marks the pair list out of date where one is past half the skin.
fn ghosts_arrived(data: &mut WorldData, recvs: &[Vec<u32>]) -> (f64, u32, bool) {
    let (mut far2, mut who) = (0.0f64, 0u32);
    for &k in recvs.iter().flatten() {
        let d2 = (data.state.position[k as usize] - data.reference[k as usize]).norm_squared();
        if d2 > far2 {
            (far2, who) = (d2, k);
        }
    }
    let half = 0.5 * data.skin_m;
    if far2 > half * half {
        data.needs_rebuild = true;
    }
    let near = (1.0 - OVERLAP_MARGIN) * half;
    (far2, who, far2 > near * near)
}

/// Receives the others' parts of an update [`DistWorld::post_update`] posted
/// (`from`: its senders, `None` where the headers name them), this rank's own `header`
/// and plate `entries` put in its place. Collective with the others' posts.
fn receive_update<C: Comm>(
    comm: &mut C,
    mut posted: Posted,
    from: Option<Vec<usize>>,
    header: Vec<u8>,
    entries: Vec<u8>,
    recvs: &[Vec<u32>],
    turns: bool,
) -> Result<Arrived> {
    let me = comm.rank() as u32;
    match from {
        Some(from) => {
            let got = comm.complete_posted(posted, &from);
            read_messages_from_all(me, recvs, turns, header, entries, got)
        }
        None => {
            let headers = comm.complete_header(&mut posted);
            let from = senders(me, recvs, &headers)?;
            // Every rank's plate entries, where any rank has some, in one all-gather
            // (a few rounds however many ranks), not a message from each rank on a
            // plate to every other. The headers say alike on every rank whether any has.
            let plates = if headers.iter().any(|h| entries_len(h) > 0) {
                comm.all_gather(entries)
            } else {
                vec![Vec::new(); recvs.len()]
            };
            let got = comm.complete_posted(posted, &from);
            read_messages_with_headers(me, recvs, turns, headers, plates, &from, got)
        }
    }
}

/// Where each failure of `failures` happened: its bond's contact point, from both
/// particles' positions now (the end of the failure's step, the ghost's included).
fn place_failures(failures: &mut [FailureRecord], ids: &[u32], data: &WorldData) {
    let (x, r) = (&data.state.position, &data.model.radius);
    for f in failures {
        let [i, j] = f
            .failure
            .particles
            .map(|g| ids.binary_search(&g).expect("a bond's particles are local"));
        f.failure.position = failure_point(x[i], x[j], r[i], r[j]);
    }
}

/// The energy-growth check of a split world: the baseline summed over every rank at
/// the first step, and this rank's part of the work put in since (fixed particles
/// and loads it owns).
#[derive(Clone, Debug, Default)]
struct GlobalEnergy {
    baseline: Option<crate::engine::sanity::EnergyBaseline>,
    work_in_j: f64,
}

/// The plate reactions summed over every rank: inside the step where a plate's
/// motion reads its reaction (a servo), after it otherwise, the entries then riding
/// in the ghost update (one synchronisation a step instead of two).
struct PlateSum<'a, C: Comm> {
    comm: &'a mut C,
    ids: &'a [u32],
    owner: &'a [u32],
    /// Whether the sum waits for the ghost update (decided from the plates' motions,
    /// which every rank holds alike, before the step).
    defer: bool,
    failed: bool,
    ran: bool,
    peer_failed: bool,
    spent: Duration,
    /// This rank's entries ([`owned_plate_entries`]), when deferred.
    entries: Vec<u8>,
    /// Each plate's displacement this step, when deferred.
    dx_m: Vec<Vec3>,
    /// The last step's update, completed between the halves of the passes.
    overlap: Option<Overlap<'a>>,
}

/// What an overlapped step's hook completes between its halves.
struct Overlap<'a> {
    pending: Option<Pending>,
    recvs: &'a [Vec<u32>],
    failures: &'a mut Vec<FailureRecord>,
    done: Option<Completed>,
    wait: Duration,
}

/// Whether a split world sums its plate reactions after the step, in the ghost
/// update: when no plate's motion reads its reaction.
fn plate_sum_deferred(plates: &[Plate]) -> bool {
    !plates
        .iter()
        .any(|p| matches!(p.motion, PlateMotion::ForceControlled { .. }))
}

/// This rank's owned touching plate contacts, 32 bytes each: global particle, plate,
/// force on the plate.
fn owned_plate_entries(
    store: &PlateContactStore,
    ids: &[u32],
    owner: &[u32],
    me: u32,
    w: &mut Writer,
) {
    for (k, _, o) in store.touching.iter() {
        let pair = &store.pairs[k];
        if owner[pair[0] as usize] == me {
            w.u32(ids[pair[0] as usize]);
            w.u32(pair[1]);
            w.f64s(o.force_j.as_slice());
        }
    }
}

/// Every rank's plate entries ([`owned_plate_entries`], each reader at its first
/// entry) summed per plate in particle order, the order of one rank's sum.
fn sum_plate_entries<'a>(plates: &mut [Plate], readers: impl Iterator<Item = Reader<'a>>) {
    let mut all: Vec<(u32, u32, Vec3)> = Vec::new();
    for mut r in readers {
        while !r.done() {
            let (id, plate) = (r.u32(), r.u32());
            all.push((id, plate, Vec3::new(r.f64(), r.f64(), r.f64())));
        }
    }
    all.sort_by_key(|e| (e.0, e.1));
    for p in plates.iter_mut() {
        p.reaction = Vec3::zeros();
    }
    for (_, plate, f) in all {
        plates[plate as usize].reaction += f;
    }
}

impl<C: Comm> PlateSum<'_, C> {
    /// Sends this rank's owned touching plate contacts to every rank, and sums every
    /// rank's per plate in particle order.
    fn sum(&mut self, plates: &mut [Plate], store: Option<&PlateContactStore>) {
        let t0 = Instant::now();
        self.ran = true;
        let me = self.comm.rank() as u32;
        let mut w = Writer::default();
        w.u8(self.failed as u8);
        if let Some(c) = store {
            owned_plate_entries(c, self.ids, self.owner, me, &mut w);
        }
        let got = self.comm.all_gather(w.0);
        let readers = got.iter().map(|buf| {
            let mut r = Reader::new(buf);
            if r.u8() != 0 {
                self.peer_failed = true;
            }
            r
        });
        sum_plate_entries(plates, readers);
        self.spent += t0.elapsed();
    }
}

impl<'a, C: Comm> PlateSum<'a, C> {
    fn new(comm: &'a mut C, ids: &'a [u32], owner: &'a [u32], defer: bool) -> Self {
        PlateSum {
            comm,
            ids,
            owner,
            defer,
            failed: false,
            ran: false,
            peer_failed: false,
            spent: Duration::ZERO,
            entries: Vec::new(),
            dx_m: Vec::new(),
            overlap: None,
        }
    }
}

impl<C: Comm> StepHook for PlateSum<'_, C> {
    fn between_halves(&mut self, data: &mut WorldData) -> Result<()> {
        let Some(o) = &mut self.overlap else {
            return Ok(());
        };
        let Some(p) = o.pending.take() else {
            return Ok(());
        };
        let t0 = Instant::now();
        let c = complete_update(self.comm, p, o.recvs, self.ids, o.failures, data, true);
        o.wait += t0.elapsed();
        let c = c?;
        let stop = c.peer_failed;
        o.done = Some(c);
        if stop {
            return Err(DembondError::Other("another rank stopped the run".into()));
        }
        Ok(())
    }

    fn plate_reactions(&mut self, plates: &mut [Plate], pairs: &PlateContactStore) -> bool {
        if self.defer {
            self.ran = true;
            let mut w = Writer(std::mem::take(&mut self.entries));
            let me = self.comm.rank() as u32;
            owned_plate_entries(pairs, self.ids, self.owner, me, &mut w);
            self.entries = w.0;
            false
        } else {
            self.sum(plates, Some(pairs));
            true
        }
    }

    fn plate_displaced(&mut self, dx_m: Vec3) {
        self.dx_m.push(dx_m);
    }
}

impl<C: Comm> DistWorld<C> {
    /// Splits `world` over the ranks of `comm`. Every rank passes the same world (as
    /// each builds it from the same scene, or loads it from the same checkpoint); each
    /// keeps its part. [`DistWorld::from_root`] gives the same parts with only rank 0
    /// holding the world. Collective.
    pub fn new(world: World, comm: C, opts: DistOptions) -> Result<Self> {
        check_options(&opts)?;
        let n = world.len();
        let size = comm.size();
        let me = comm.rank();
        // Nominal owners for the first redistribution: every rank holds every particle,
        // so blocks of indices will do.
        let owner = (0..n).map(|k| (k * size / n.max(1)) as u32).collect();
        let skin_d_m = opts
            .decomposition_skin_m
            .unwrap_or_else(|| default_decomposition_skin_m(&world));
        Self::start_whole(world, comm, opts, owner, me == 0, (n, skin_d_m))
    }

    /// Splits rank 0's world over the ranks of `comm`, the others never holding it:
    /// rank 0 passes the world it built or read (`Ok(Some(world))`), or the error that
    /// kept it from one; the others pass `Ok(None)` (anything else there is dropped).
    /// Rank 0 hands the others what its world runs by but its particles, bonds and
    /// contacts (a few kilobytes: materials, plates, law, step, sanity checks), then
    /// sends each rank its records as a redistribution does, so its part is all a
    /// rank other than 0 ever holds; rank 0 holds the whole until then.
    ///
    /// The parts, and so the bits of every step, are those of [`DistWorld::new`] on
    /// the same world: a redistribution's cuts come from sums over the ranks (the
    /// extent and the work histogram, or the bisection's), which do not depend on
    /// which rank held what before it. Where rank 0 passes an error, every rank returns
    /// one (rank 0 its own). Collective.
    pub fn from_root(world: Result<Option<World>>, mut comm: C, opts: DistOptions) -> Result<Self> {
        check_options(&opts)?;
        let me = comm.rank();
        let (world, error) = match world {
            Ok(w) if me == 0 => (w, None),
            Ok(_) => (None, None),
            Err(e) => (None, (me == 0).then_some(e)),
        };
        let skin = |w: &World| {
            opts.decomposition_skin_m
                .unwrap_or_else(|| default_decomposition_skin_m(w))
        };
        let head = world.as_ref().map(|w| RootStart {
            shared: parts::local_data(w.data(), &Part::default()).0,
            settings: w.run_settings(),
            n_global: w.len() as u64,
            skin_d_m: skin(w),
        });
        let shared = share(&mut comm, head);
        if let Some(e) = error {
            return Err(e);
        }
        let head = shared.map_err(|_| {
            DembondError::Other(format!(
                "rank {me}: rank 0 has no world to split (it could not make or read it)"
            ))
        })?;
        let world = match world {
            Some(w) => w,
            None => World::made_of(head.shared, head.settings),
        };
        let n = world.len();
        let whole = (head.n_global as usize, head.skin_d_m);
        Self::start_whole(world, comm, opts, vec![0; n], true, whole)
    }

    /// [`DistWorld::start`] on `world`, particles 0.. of the whole (all of them, or none
    /// on a rank that is handed its part), `owner` their owners until the first
    /// redistribution, its failure log kept where `keeps_log` (on one rank only), and
    /// the whole world's particle count and decomposition skin (m). Collective.
    fn start_whole(
        world: World,
        comm: C,
        opts: DistOptions,
        owner: Vec<u32>,
        keeps_log: bool,
        (n_global, skin_d_m): (usize, f64),
    ) -> Result<Self> {
        let d = world.data();
        let serial = d
            .bonds
            .pairs
            .iter()
            .enumerate()
            .map(|(b, p)| (*p, b as u64))
            .collect();
        let prior_failures = if keeps_log {
            d.bonds.broken.clone()
        } else {
            Vec::new()
        };
        let ids = (0..world.len() as u32).collect();
        Self::start(
            world,
            comm,
            opts,
            Start {
                ids,
                owner,
                serial,
                failures: Vec::new(),
                prior_failures,
                n_global,
                skin_d_m,
            },
        )
    }

    /// The split world of `local` (this rank's first world, before the first
    /// redistribution) and `s`; redistributes. Collective.
    fn start(world: World, comm: C, opts: DistOptions, s: Start) -> Result<Self> {
        let size = comm.size();
        let sanity = world.sanity().clone();
        let sanity_allows_growth = sanity.allows(Allow::EnergyGrowth);
        let critical = world.critical().clone();
        let durations_at_split = world.counters().contact_durations;
        let mut local = world;
        let mut parts_sanity = sanity.clone();
        if !parts_sanity.allows(Allow::EnergyGrowth) {
            parts_sanity.allow.push(Allow::EnergyGrowth);
        }
        local.set_sanity(parts_sanity)?;
        local.data_mut().bonds.broken.clear();
        let mut w = DistWorld {
            comm,
            anchor: local.state().position.clone(),
            local,
            opts,
            ids: s.ids,
            owner: s.owner,
            recvs: vec![Vec::new(); size],
            sends: vec![Vec::new(); size],
            serial: s.serial,
            placement: Placement::Slabs(Vec::new()),
            skin_d_m: s.skin_d_m,
            failures: s.failures,
            prior_failures: s.prior_failures,
            sanity,
            n_global: s.n_global,
            timers_before: StageTimers::default(),
            updates_before: PairListUpdates::default(),
            exchange: Duration::ZERO,
            redistribute: Duration::ZERO,
            gathers: Duration::ZERO,
            redistributions: 0,
            busy_at_check: 0.0,
            plate_wait: Duration::ZERO,
            critical,
            durations_at_split,
            slab_work: Vec::new(),
            speed: Vec::new(),
            energy: (!sanity_allows_growth).then(GlobalEnergy::default),
            ghosts_to_all: false,
            pending: None,
            halves: None,
            halves_key: [0; 5],
            drift2: 0.0,
            ghosts_near_limit: false,
            overlapped_steps: 0,
        };
        w.redistribute()?;
        Ok(w)
    }

    /// This rank.
    pub fn rank(&self) -> usize {
        self.comm.rank()
    }

    /// Number of ranks.
    pub fn size(&self) -> usize {
        self.comm.size()
    }

    /// Particles in the whole world.
    pub fn global_len(&self) -> usize {
        self.n_global
    }

    /// This rank's world: its owned particles and ghosts (only owned particles'
    /// forces are complete).
    pub fn local(&self) -> &World {
        &self.local
    }

    /// This rank's world, to set its particles' state between steps (as
    /// [`World::state_mut`]: a non-finite value is refused by the next step).
    pub fn local_mut(&mut self) -> &mut World {
        &mut self.local
    }

    /// The global index of each of this rank's particles (ascending: local index k
    /// is the `k`-th smallest).
    pub fn global_ids(&self) -> &[u32] {
        &self.ids
    }

    /// The ranks, for a collective of a layer above (every rank calls it at the same
    /// point, as every collective).
    pub fn comm(&mut self) -> &mut C {
        &mut self.comm
    }

    /// Whether this rank owns its world's particle `k`.
    pub fn owns(&self, k: usize) -> bool {
        self.owner[k] == self.comm.rank() as u32
    }

    /// The plates (the same on every rank, reactions summed over all).
    pub fn plates(&self) -> &[Plate] {
        self.local.plates()
    }

    /// Redistributions since the split (the first included).
    pub fn redistributions(&self) -> u64 {
        self.redistributions
    }

    /// Advances every rank by one step. Collective: if one rank fails, every rank
    /// returns an error (the failing one its own).
    pub fn step(&mut self) -> Result<()> {
        self.run(1)
    }

    /// Runs `n` steps. Collective. Where it may (more than one step, no servo plate,
    /// [`DistOptions::overlap`]), each
    /// step's ghost update travels while the next step computes the bonds and
    /// contacts that need no ghost ([`DistWorld::step_overlapped`]); the last
    /// update is complete when this returns, so what a caller reads between calls is
    /// as after [`DistWorld::step`].
    pub fn run(&mut self, n: u64) -> Result<()> {
        for _ in 0..n {
            if n > 1 && self.can_overlap() {
                self.step_overlapped()?;
            } else {
                self.settle()?;
                self.step_blocking()?;
            }
        }
        self.settle()
    }

    /// Whether the next step may leave its ghost update in flight: more than one rank,
    /// the plate sum deferred to the update,
    /// the energy check's baseline taken, and the overlap not turned off.
    fn can_overlap(&self) -> bool {
        self.opts.overlap
            && self.comm.size() > 1
            && plate_sum_deferred(&self.local.data().plates)
            && self.energy.as_ref().is_none_or(|e| e.baseline.is_some())
    }

    /// One step whose ghost update waits for nothing: posted and completed within it.
    fn step_blocking(&mut self) -> Result<()> {
        let listed = if self.energy.as_ref().is_some_and(|e| e.baseline.is_none()) {
            // The baseline counts the contacts touching now, and a split world lists
            // its pairs at its first step: list them first, as that step would (a
            // failure there fails this step, below, on every rank alike).
            let listed = self.local.check_inputs_and_pairs();
            self.take_energy_baseline();
            listed
        } else {
            Ok(())
        };
        let plates_on = self.local.kernels().plates && self.local.kernels().contacts.is_some();
        let defer = plate_sum_deferred(&self.local.data().plates);
        // The lists brought up to date first, for the halves (and the particles the
        // gather and integration run over: the owned ones) to be theirs.
        let listed = listed.and_then(|()| self.local.check_inputs_and_pairs());
        if listed.is_ok() {
            self.update_halves();
        }
        let mut hook = PlateSum::new(&mut self.comm, &self.ids, &self.owner, defer);
        let result = listed.and_then(|()| self.local.step_with(&mut hook, self.halves.as_ref()));
        if plates_on && !hook.ran && !defer {
            // Failed before the plate pass: take part in the sum all the same.
            hook.failed = true;
            hook.sum(&mut self.local.data_mut().plates, None);
        }
        // Deferred: this rank's entries go out with the ghost update (none if the
        // step failed; the failure flag goes with them).
        let plate_entries = (plates_on && defer).then(|| std::mem::take(&mut hook.entries));
        let plate_dx_m = std::mem::take(&mut hook.dx_m);
        let peer_failed = hook.peer_failed;
        self.exchange += hook.spent;
        self.plate_wait += hook.spent;
        self.note_critical();
        let logged = self.log_failures();
        let (check_energy, mine) = self.energy_terms();
        let (drift2, peer_failed2, sums, plate_bufs) =
            self.update_ghosts(result.is_err(), mine, plate_entries)?;
        // What an overlapped step next reads of this update.
        self.drift2 = drift2;
        if let Some(bufs) = plate_bufs
            && result.is_ok()
            && !peer_failed2
        {
            self.finish_plate_sum(&bufs, &plate_dx_m);
        }
        // Where a failure is logged needs the ghost's position at the end of the step,
        // which the ghost update has just brought.
        let d = self.local.data();
        place_failures(&mut self.failures[logged..], &self.ids, d);
        if let Err(e) = result {
            return Err(self.in_global_terms(e));
        }
        if peer_failed || peer_failed2 {
            return Err(self.peer_stopped());
        }
        if check_energy {
            self.check_global_energy(sums, self.local.checked_at())?;
        }
        let half = 0.5 * self.skin_d_m;
        // Past the drift allowance, or (checked only then, on every rank alike) when
        // the ranks' compute times have spread.
        if drift2 > half * half || (self.balance_check_due() && self.imbalanced()) {
            self.redistribute()?;
        }
        Ok(())
    }

    /// One step that completes the last step's ghost update between the halves of its
    /// passes and leaves its own in flight. Collective.
    ///
    /// - The bonds and sphere pairs that name no ghost are computed first, while the
    ///   other ranks' updates travel; then the update is completed (the ghosts' state
    ///   written), then the rest ([`PassHalves`]). Each pair's result goes to its own
    ///   slot and the gather reads them all after, so the bits are those of a blocking
    ///   step.
    /// - What the update's header decides (another rank's failure, the energy check,
    ///   the drift behind a redistribution) is known one step late. A rank whose
    ///   step fails posts its update with the failure flag and completes it before
    ///   returning; a rank that learns of another's failure returns without posting:
    ///   no message is ever left without its receive.
    /// - The pair lists and the decomposition are kept valid with a margin
    ///   ([`OVERLAP_MARGIN`]): a step whose own pair list is out of date, or whose
    ///   ghosts came within the margin of the skin's limit at the last update,
    ///   completes the update before its passes (no overlap that step); a
    ///   redistribution is decided on the last known drift with the margin taken off
    ///   the allowance, on the exact drift after a completion. A ghost found past the
    ///   limit once its state arrives (it moved more than the margin in one step)
    ///   stops the run with an error naming it, never a silent result.
    fn step_overlapped(&mut self) -> Result<()> {
        if self.pending.is_some() && (self.local.data().needs_rebuild || self.ghosts_near_limit) {
            // A rebuild lists the pairs of every ghost where it is now.
            self.settle()?;
        }
        let listed = self.local.check_inputs_and_pairs();
        if listed.is_ok() {
            self.update_halves();
        }
        let mut hook = PlateSum::new(&mut self.comm, &self.ids, &self.owner, true);
        hook.overlap = Some(Overlap {
            pending: self.pending.take(),
            recvs: &self.recvs,
            failures: &mut self.failures,
            done: None,
            wait: Duration::ZERO,
        });
        let result = listed.and_then(|()| self.local.step_with(&mut hook, self.halves.as_ref()));
        let plates_on = self.local.kernels().plates && self.local.kernels().contacts.is_some();
        let entries = if plates_on {
            std::mem::take(&mut hook.entries)
        } else {
            Vec::new()
        };
        let plate_dx_m = std::mem::take(&mut hook.dx_m);
        let o = hook.overlap.take().expect("set above");
        let (left, done) = (o.pending, o.done);
        // (The wait is outside the pass timers, unlike the blocking plate sum's.)
        self.exchange += o.wait;

        let mut err = result.err();
        // The last step's update: completed between the halves, or (the step failed
        // before them) now.
        let completed = match left {
            Some(p) => Some(self.complete(p, false)),
            None => {
                self.overlapped_steps += done.is_some() as u64;
                done.map(Ok)
            }
        };
        let mut peer_failed = false;
        match completed {
            Some(Ok(c)) => {
                peer_failed = c.peer_failed;
                if let Err(e) = self.finish_completed(c) {
                    err.get_or_insert(e);
                }
            }
            Some(Err(e)) => {
                err.get_or_insert(e);
            }
            None => {}
        }
        if peer_failed {
            // The others have stopped and wait for nothing from this rank.
            return Err(self.peer_stopped());
        }
        self.note_critical();
        let logged = self.log_failures();
        let (check_energy, mine) = self.energy_terms();
        let (header, _) = self.ghost_header(err.is_some(), mine);
        let t0 = Instant::now();
        let (posted, from) = self.post_update(&header, &entries);
        self.exchange += t0.elapsed();

        self.pending = Some(Pending {
            posted,
            from,
            header,
            entries,
            logged,
            plate_dx_m,
            plates_on,
            check_energy,
            checked_at: self.local.checked_at(),
        });
        if let Some(e) = err {
            // Every other rank learns of it from this update.
            let _ = self.settle();
            return Err(self.in_global_terms(e));
        }
        let half = 0.5 * self.skin_d_m;
        let allowance = half - OVERLAP_MARGIN * half;
        if self.drift2 > allowance * allowance || self.balance_check_due() {
            // Every rank holds the same drift and step: every rank settles here.
            self.settle()?;
            if self.drift2 > allowance * allowance
                || (self.balance_check_due() && self.imbalanced())
            {
                self.redistribute()?;
            }
        }
        Ok(())
    }

    /// Completes the ghost update in flight, if any, and acts on what it brought.
    /// Collective (every rank settles at the same step, or in its own step's course).
    fn settle(&mut self) -> Result<()> {
        let Some(p) = self.pending.take() else {
            return Ok(());
        };
        let c = self.complete(p, false)?;
        let peer_failed = c.peer_failed;
        let r = self.finish_completed(c);
        if peer_failed {
            return Err(self.peer_stopped());
        }
        r
    }

    /// [`complete_update`] of `p` on this rank's world.
    fn complete(&mut self, p: Pending, mid_step: bool) -> Result<Completed> {
        let t0 = Instant::now();
        let d = self.local.data_mut();
        let c = complete_update(
            &mut self.comm,
            p,
            &self.recvs,
            &self.ids,
            &mut self.failures,
            d,
            mid_step,
        );
        self.exchange += t0.elapsed();
        c
    }

    /// What a completed update decides: the deferred plate sum and plate work of its
    /// step, its energy check, the drift and the ghosts' nearness to the skin's limit
    /// for the next steps. An error where the energy check fails or another rank
    /// failed.
    fn finish_completed(&mut self, c: Completed) -> Result<()> {
        if c.peer_failed {
            return Err(self.peer_stopped());
        }
        if c.plates_on {
            self.finish_plate_sum(&c.plates, &c.plate_dx_m);
        }
        self.drift2 = c.drift2;
        self.ghosts_near_limit = c.near_limit;
        if c.check_energy {
            self.check_global_energy(c.sums, c.checked_at)?;
        }
        Ok(())
    }

    /// Every rank's plate entries summed into the plates' reactions, then the plate
    /// work as the step would have done it: plate by plate, `reaction · dx`.
    fn finish_plate_sum(&mut self, bufs: &[Vec<u8>], plate_dx_m: &[Vec3]) {
        let d = self.local.data_mut();
        sum_plate_entries(&mut d.plates, bufs.iter().map(|b| Reader::new(b)));
        for (p, dx) in d.plates.iter().zip(plate_dx_m) {
            d.plate_work_j -= p.reaction.dot(dx);
        }
    }

    /// The pass halves of the local lists as they are now (kept while the lists are
    /// the same): runs of bond blocks and sphere pairs that name no ghost, and the
    /// rest; and the runs of owned particles, which alone are gathered and
    /// integrated.
    fn update_halves(&mut self) {
        let d = self.local.data();
        let u = self.local.pair_list_updates();
        let key = [
            u.full,
            u.partial,
            d.bonds.len() as u64,
            d.contacts.pairs.len() as u64,
            self.redistributions,
        ];
        if self.halves.is_some() && self.halves_key == key {
            return;
        }
        let me = self.comm.rank() as u32;
        let ghost: Vec<bool> = self.owner.iter().map(|&o| o != me).collect();
        let names_ghost = |p: &[u32; 2]| ghost[p[0] as usize] || ghost[p[1] as usize];
        let lanes = crate::engine::bond::blocks::LANES;
        let bond_groups = d.bonds.pairs.chunks(lanes * HALF_GROUP_BLOCKS);
        let bond_blocks = runs(
            bond_groups.map(|g| g.iter().any(names_ghost)),
            HALF_GROUP_BLOCKS,
            d.bonds.blocks(),
        );
        let pairs = &d.contacts.pairs;
        let sphere_pairs = runs(
            pairs
                .chunks(HALF_GROUP_PAIRS)
                .map(|g| g.iter().any(names_ghost)),
            HALF_GROUP_PAIRS,
            pairs.len(),
        );
        let mut particles: Vec<std::ops::Range<usize>> = Vec::new();
        for (k, _) in ghost.iter().enumerate().filter(|(_, g)| !**g) {
            match particles.last_mut() {
                Some(last) if last.end == k => last.end = k + 1,
                _ => particles.push(k..k + 1),
            }
        }
        self.halves = Some(PassHalves {
            bond_blocks,
            sphere_pairs,
            particles,
        });
        self.halves_key = key;
    }

    /// A rebuild's re-estimate of this part found a lower step: keep it with its
    /// particle as the whole world numbers it.
    fn note_critical(&mut self) {
        if self.local.critical().critical_s < self.critical.critical_s {
            let c = self.local.critical();
            self.critical = c.renumbered(self.ids[c.particle.min(self.ids.len() - 1)] as usize);
        }
    }

    /// Logs this step's failures of bonds whose first particle is owned here, in
    /// global terms (their positions wait for the ghosts: [`place_failures`]); returns
    /// where they start in the log. The parts' failure logs are emptied here every
    /// step.
    fn log_failures(&mut self) -> usize {
        let me = self.comm.rank() as u32;
        let broken = std::mem::take(&mut self.local.data_mut().bonds.broken);
        let logged = self.failures.len();
        for mut f in broken {
            let [i, j] = f.particles;
            let g = [self.ids[i as usize], self.ids[j as usize]];
            let serial = self.serial.remove(&g).expect("a local bond has its serial");
            if self.owner[i as usize] == me {
                f.particles = g;
                self.failures.push(FailureRecord {
                    serial,
                    failure: f,
                    across_ranks: self.owner[j as usize] != me,
                });
            }
        }
        logged
    }

    /// Whether this step's header carries the energy check's terms, and this rank's
    /// terms: its owned particles' kinetic energy and gravity potential, and the work
    /// put in so far.
    fn energy_terms(&mut self) -> (bool, [f64; 3]) {
        let me = self.comm.rank() as u32;
        let check_energy = self.energy.is_some()
            && self
                .local
                .state()
                .step
                .is_multiple_of(crate::engine::sanity::ENERGY_CHECK_EVERY_STEPS);
        let owned = |k: usize| self.owner[k] == me;
        let mine = if let Some(e) = &mut self.energy {
            e.work_in_j += self
                .local
                .work_of_fixed_and_loads_where(self.local.dt(), owned);
            if check_energy {
                let p = self.local.particle_energies_where(owned);
                [p.kinetic_j(), p.gravity_potential_j, e.work_in_j]
            } else {
                [0.0; 3]
            }
        } else {
            [0.0; 3]
        };
        (check_energy, mine)
    }

    /// The energy-growth check on every rank's sums (in rank order: every rank
    /// decides alike) of the step `at`.
    fn check_global_energy(
        &self,
        sums: [f64; 3],
        at: crate::engine::sanity::CheckedAt,
    ) -> Result<()> {
        let Some(b) = self.energy.as_ref().and_then(|e| e.baseline) else {
            return Ok(());
        };
        let now = crate::engine::sanity::EnergyNow {
            kinetic_j: sums[0],
            gravity_potential_j: sums[1],
            plate_work_j: self.local.data().plate_work_j,
            work_in_j: sums[2],
        };
        crate::engine::sanity::check_energy_growth(&b, &now, self.sanity.energy_growth_factor, at)
    }

    /// A local error with its particle as the whole world numbers it.
    fn in_global_terms(&self, e: DembondError) -> DembondError {
        match e {
            DembondError::NonFinite {
                quantity,
                particle,
                step,
                time_s,
                value,
            } => DembondError::NonFinite {
                quantity,
                particle: self.ids[particle] as usize,
                step,
                time_s,
                value,
            },
            e => e,
        }
    }

    /// The error of a rank that learnt another stopped the run.
    fn peer_stopped(&self) -> DembondError {
        DembondError::Other(format!(
            "rank {}: another rank stopped the run at step {}",
            self.comm.rank(),
            self.local.state().step
        ))
    }

    /// Whether this step is one of the rebalance checks (every rank alike).
    fn balance_check_due(&self) -> bool {
        self.local
            .state()
            .step
            .is_multiple_of(BALANCE_CHECK_EVERY_STEPS)
    }

    /// Whether the slowest rank's compute time (its world's passes, less its wait in
    /// the plate sum) since the last check exceeds the mean by
    /// [`REBALANCE_THRESHOLD`]; each rank's speed (its slab's work over that time) is
    /// kept for the next cuts. Collective.
    fn imbalanced(&mut self) -> bool {
        let s = self.stage_seconds();
        let busy =
            s.bonds + s.contacts + s.gather + s.integrate + s.pairs - self.plate_wait.as_secs_f64();
        let since = busy - self.busy_at_check;
        self.busy_at_check = busy;
        let mut w = Writer::default();
        w.f64(since);
        let got = self.comm.all_gather(w.0);
        let t: Vec<f64> = got.iter().map(|b| Reader::new(b).f64()).collect();
        let mean = t.iter().sum::<f64>() / t.len() as f64;
        let max = t.iter().fold(0.0f64, |a, &b| a.max(b));
        if !(mean > 0.0 && t.iter().all(|&x| x > 0.0)) {
            return false;
        }
        self.speed = t
            .iter()
            .zip(&self.slab_work)
            .map(|(&secs, &w)| w.max(1) as f64 / secs)
            .collect();
        max > REBALANCE_THRESHOLD * mean
    }

    /// The energy-growth check's baseline: kinetic and elastic energy and gravity
    /// potential of the whole world ([`DistWorld::energies`]). Collective.
    fn take_energy_baseline(&mut self) {
        let e = self.energies();
        if let Some(g) = &mut self.energy {
            g.baseline = Some(crate::engine::sanity::EnergyBaseline {
                stored_j: e.kinetic_j() + e.bond_strain_j + e.contact_strain_j,
                gravity_potential_j: e.gravity_potential_j,
                plate_work_j: e.plate_work_j,
            });
            g.work_in_j = 0.0;
        }
    }

    /// Sends the owned particles' new state to the ranks holding them as ghosts and
    /// overwrites this rank's ghosts; returns the largest squared drift since the
    /// decomposition over every rank, whether another rank failed, the sums over
    /// every rank (in rank order) of `mine`, this rank's energy-check terms, and,
    /// where `plate_entries` holds this rank's deferred plate entries, every rank's
    /// (in rank order). One synchronisation: the entries travel with the header.
    #[allow(clippy::type_complexity)]
    fn update_ghosts(
        &mut self,
        failed: bool,
        mine: [f64; 3],
        plate_entries: Option<Vec<u8>>,
    ) -> Result<(f64, bool, [f64; 3], Option<Vec<Vec<u8>>>)> {
        let t0 = Instant::now();
        let me = self.comm.rank() as u32;
        let (header, mut drift2) = self.ghost_header(failed, mine);
        let turns = self.local.data().effects.orientation;
        let deferred = plate_entries.is_some();
        // Posted and completed at once: the overlapped step's messages (none left in
        // flight here, the step having settled first).
        let entries = plate_entries.unwrap_or_default();
        let (posted, from) = self.post_update(&header, &entries);
        let (headers, peers, got, plates) = receive_update(
            &mut self.comm,
            posted,
            from,
            header,
            entries,
            &self.recvs,
            turns,
        )?;
        let (peer_failed, d2, sums) = read_headers(&headers);
        drift2 = drift2.max(d2);
        let data = self.local.data_mut();
        write_ghosts(&mut data.state, me, &self.recvs, turns, &peers, &got)?;
        self.ghosts_near_limit = ghosts_arrived(data, &self.recvs).2;
        self.exchange += t0.elapsed();
        Ok((drift2, peer_failed, sums, deferred.then_some(plates)))
    }

    /// The header of this rank's ghost update: whether it failed, its largest squared
    /// drift since the decomposition, and its energy-check terms.
    fn ghost_header(&self, failed: bool, mine: [f64; 3]) -> (Vec<u8>, f64) {
        let me = self.comm.rank() as u32;
        let s = self.local.state();
        let drift_of = |k: usize| (s.position[k] - self.anchor[k]).norm_squared();
        // Over the runs of owned particles where they are known (every step after
        // the first since a redistribution), with no test of each particle's owner:
        // the same particles, and a maximum is the same in any order.
        let drift2 = match &self.halves {
            Some(h) => h
                .particles
                .iter()
                .flat_map(Clone::clone)
                .map(drift_of)
                .fold(0.0f64, f64::max),
            None => (0..s.position.len())
                .filter(|&k| self.owner[k] == me)
                .map(drift_of)
                .fold(0.0f64, f64::max),
        };
        let mut w = Writer(Vec::with_capacity(GHOST_HEADER_BYTES));
        w.u8(failed as u8);
        w.f64(drift2);
        for x in mine {
            w.f64(x);
        }
        (w.0, drift2)
    }

    /// Posts this rank's ghost update ([`Comm::post_any_len`]) and says whose updates
    /// will come:
    /// - while every rank holds ghosts of every other, one message to each
    ///   ([`DistWorld::messages_to_all`]), and from each;
    /// - otherwise the header, with the plate entries' length, is all-gathered
    ///   ([`Comm::post_with_header`], an `MPI_Iallgather`: a few rounds however many
    ///   ranks), and the ghosts go to each neighbour; the completion all-gathers the
    ///   plate entries where a header announces some (only the ranks with particles on
    ///   a plate have any), and the senders are known from the headers (`None`;
    ///   [`senders`]).
    fn post_update(&mut self, header: &[u8], entries: &[u8]) -> (Posted, Option<Vec<usize>>) {
        if self.ghosts_to_all {
            let (send, from) = self.messages_to_all(header, entries);
            return (self.comm.post_any_len(send), Some(from));
        }
        let send = self.update_messages(&[], &[], false);
        let h = with_entries_len(header, entries);
        (self.comm.post_with_header(send, h), None)
    }

    /// The ghost update as one message to every other rank (while every rank holds
    /// ghosts of every other): header, the plate entries' length and the entries, the
    /// ghosts' state; and the ranks whose messages come.
    fn messages_to_all(
        &self,
        header: &[u8],
        entries: &[u8],
    ) -> (Vec<(usize, Vec<u8>)>, Vec<usize>) {
        let send = self.update_messages(&with_entries_len(header, entries), entries, true);
        let me = self.comm.rank();
        let from = (0..self.recvs.len()).filter(|&r| r != me).collect();
        (send, from)
    }

    /// The messages of a ghost update: to each other rank `prefix`, the plate
    /// `entries` and the ghosts it holds of this rank; to every other rank where
    /// `every_rank`, to the neighbours only otherwise.
    fn update_messages(
        &self,
        prefix: &[u8],
        entries: &[u8],
        every_rank: bool,
    ) -> Vec<(usize, Vec<u8>)> {
        let me = self.comm.rank();
        let s = self.local.state();
        let turns = self.local.data().effects.orientation;
        self.sends
            .iter()
            .enumerate()
            .filter(|(to, ks)| *to != me && (every_rank || !ks.is_empty()))
            .map(|(to, ks)| {
                let mut w = Writer(Vec::with_capacity(
                    prefix.len() + entries.len() + ks.len() * ghost_bytes(turns),
                ));
                w.0.extend_from_slice(prefix);
                w.0.extend_from_slice(entries);
                ghosts_of(s, ks, turns, &mut w);
                (to, w.0)
            })
            .collect()
    }

    /// New slab cuts, and every particle, bond and touching contact to the ranks that
    /// need it; the local world made afresh from what arrived. Collective.
    fn redistribute(&mut self) -> Result<()> {
        let t0 = Instant::now();
        let size = self.comm.size();
        let me = self.comm.rank() as u32;
        let axis = self.opts.axis;
        // The old part is only read for its records from here on: its rapier pipeline
        // goes first (at a start from rank 0, the whole world's).
        self.local.release_pair_source();
        let d = self.local.data();
        let n = self.ids.len();
        let owned = |k: usize| self.owner[k] == me;
        // Extent along the axis and the largest radius.
        let (mut lo, mut hi, mut rmax) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
        for k in (0..n).filter(|&k| owned(k)) {
            let z = d.state.position[k][axis];
            lo = lo.min(z);
            hi = hi.max(z);
            rmax = rmax.max(d.model.radius[k]);
        }
        let mut w = Writer::default();
        w.f64s(&[lo, hi, rmax]);
        for buf in self.comm.all_gather(w.0) {
            let mut r = Reader::new(&buf);
            lo = lo.min(r.f64());
            hi = hi.max(r.f64());
            rmax = rmax.max(r.f64());
        }
        // Each particle weighs what its share of a step costs: measured on the default
        // cylinder, a particle's gather and integration about six times a bond end's
        // or a candidate contact end's work.
        let work_of = |k: usize| {
            (PARTICLE_WEIGHT + d.bonds.csr.of(k).len() + d.contacts.csr.of(k).len()) as u64
        };
        // Equal work per rank, or work in proportion to each rank's measured speed once
        // it is known (the same numbers on every rank, so the same cuts).
        let share: Vec<f64> = if self.speed.len() == size {
            self.speed.clone()
        } else {
            vec![1.0; size]
        };
        let (placement, slab_work) = match self.opts.layout {
            Layout::Slabs => {
                // Cuts at equal work from the summed histogram.
                let width = if hi > lo {
                    (hi - lo) / BINS as f64
                } else {
                    1.0
                };
                let bin = |z: f64| (((z - lo) / width) as usize).min(BINS - 1);
                let mut counts = vec![0u64; BINS];
                for k in (0..n).filter(|&k| owned(k)) {
                    counts[bin(d.state.position[k][axis])] += work_of(k);
                }
                let total = self.comm.sum_u64s(&counts);
                let all: u64 = total.iter().sum();
                let mut cuts = Vec::with_capacity(size.saturating_sub(1));
                let mut acc = 0u64;
                let mut b = 0usize;
                let share_sum: f64 = share.iter().sum();
                let mut before = 0.0;
                for t in 1..size {
                    before += share[t - 1];
                    let target = (all as f64 * (before / share_sum)) as u64;
                    while b < BINS && acc + total[b] <= target {
                        acc += total[b];
                        b += 1;
                    }
                    cuts.push(lo + width * b as f64);
                }
                // Each slab's work, for the speeds the next check measures.
                let mut slab_work = vec![0u64; size];
                for (k, &c) in total.iter().enumerate() {
                    slab_work[slab_of(&cuts, lo + width * (k as f64 + 0.5)) as usize] += c;
                }
                (Placement::Slabs(cuts), slab_work)
            }
            Layout::Bisection => {
                let points: Vec<(Vec3, u64)> = (0..n)
                    .filter(|&k| owned(k))
                    .map(|k| (d.state.position[k], work_of(k)))
                    .collect();
                let tree = bisect::Tree::build(&mut self.comm, &points, &share);
                // Each box's work, summed over every rank.
                let mut mine = vec![0u64; size];
                for (x, work) in &points {
                    mine[tree.owner(x) as usize] += work;
                }
                (Placement::Tree(tree), self.comm.sum_u64s(&mine))
            }
        };
        let g = 2.0 * rmax + self.skin_d_m;
        // Who gets what.
        let new_owner: Vec<u32> = d
            .state
            .position
            .iter()
            .map(|x| placement.owner(x, axis))
            .collect();
        let mut to: Vec<(u32, u32)> = Vec::new(); // (rank, local particle)
        let mut near = Vec::new();
        for k in (0..n).filter(|&k| owned(k)) {
            near.clear();
            placement.ranks_near(&d.state.position[k], g, axis, &mut near);
            to.extend(near.iter().map(|&t| (t, k as u32)));
        }
        let mut parts: Vec<Part> = vec![Part::default(); size];
        // Each record goes straight into its destinations' lists, sized first (a clone
        // for the first of two ranks, the record itself to the last): at a start from
        // rank 0 these are every bond of the world, which a list of them before the
        // parts, and a clone each, held twice over.
        let mut bonds_for = vec![0usize; size];
        for p in d.bonds.pairs.iter().filter(|p| owned(p[0] as usize)) {
            dests(new_owner[p[0] as usize], new_owner[p[1] as usize])
                .for_each(|t| bonds_for[t as usize] += 1);
        }
        for (part, n) in parts.iter_mut().zip(bonds_for) {
            part.bonds.reserve_exact(n);
        }
        self.each_owned_pair_record(|rec| match rec {
            OwnedRecord::Bond([i, j], rec) => to_dests(new_owner[i], new_owner[j], rec, |t, r| {
                parts[t as usize].bonds.push(r);
                to.push((t, i as u32));
                to.push((t, j as u32));
            }),
            OwnedRecord::Contact([i, j], rec) => {
                to_dests(new_owner[i], new_owner[j], rec, |t, r| {
                    parts[t as usize].contacts.push(r);
                    to.push((t, i as u32));
                    to.push((t, j as u32));
                })
            }
            OwnedRecord::Plate(i, rec) => parts[new_owner[i] as usize].plate_contacts.push(rec),
        });
        to.sort_unstable();
        to.dedup();
        for (t, k) in to {
            let k = k as usize;
            parts[t as usize].particles.push(ParticleRecord::of(
                d,
                k,
                self.ids[k],
                new_owner[k],
                owned(k),
            ));
        }
        // Its records made, the old part goes before the new one comes, so a rank holds
        // one world at a time (at a start from rank 0, the whole world goes before
        // rank 0's part is made).
        let empty = parts::local_data(d, &Part::default()).0;
        add_timers(&mut self.timers_before, self.local.timers());
        self.updates_before = self.updates_before + self.local.pair_list_updates();
        let settings = self.local.run_settings();
        self.local = World::made_of(empty.clone(), settings.clone());
        let merged = Part::merge(send_parts(&mut self.comm, parts)?);
        let (data, ids) = parts::local_data(&empty, &merged);
        self.owner = merged.particles.iter().map(|p| p.owner).collect();
        self.serial = merged.bonds.iter().map(|b| (b.pair, b.serial)).collect();
        drop(merged);
        self.local = World::made_of(data, settings);
        // The part carries the split's lowest critical step in global numbering, and
        // counts the contacts whose first particle it owns.
        self.local.data_mut().critical = self.critical.clone();
        self.local
            .count_contacts_of(Some(self.owner.iter().map(|&o| o == me).collect()));
        self.ids = ids;
        self.anchor = self.local.state().position.clone();
        self.placement = placement;
        // Ghost lists: tell each owner which of its particles this rank holds.
        let mut recvs = vec![Vec::new(); size];
        for (k, &o) in self.owner.iter().enumerate() {
            if o != me {
                recvs[o as usize].push(k as u32);
            }
        }
        let asks = recvs
            .iter()
            .map(|ks: &Vec<u32>| {
                let mut w = Writer::default();
                for &k in ks {
                    w.u32(self.ids[k as usize]);
                }
                w.0
            })
            .collect();
        let got = self.comm.exchange(asks);
        let mut sends = vec![Vec::new(); size];
        for (from, buf) in got.iter().enumerate() {
            let mut r = Reader::new(buf);
            while !r.done() {
                let id = r.u32();
                let k = self.ids.binary_search(&id).map_err(|_| {
                    DembondError::Other(format!(
                        "rank {me}: rank {from} holds particle {id} as a ghost of this rank, which does not have it"
                    ))
                })?;
                sends[from].push(k as u32);
            }
        }
        self.recvs = recvs;
        self.sends = sends;
        // Every rank a neighbour of every other (two ranks, or a few thick ones): the
        // ghost update is then one exchange with everyone, header included, which
        // is one synchronisation a step instead of two.
        let peers = self.ghost_peers() as u32;
        self.ghosts_to_all = self
            .comm
            .all_gather_same_len(peers.to_le_bytes().to_vec())
            .iter()
            .all(|b| b[..] == ((size - 1) as u32).to_le_bytes());
        self.slab_work = slab_work;
        self.redistributions += 1;
        // Every particle at its anchor and its Verlet reference: nothing has drifted.
        debug_assert!(self.pending.is_none(), "settled before a redistribution");
        self.drift2 = 0.0;
        self.ghosts_near_limit = false;
        self.halves = None;
        self.redistribute += t0.elapsed();
        Ok(())
    }

    /// The bonds, touching contacts and touching plate contacts whose first particle
    /// this rank owns, as records, with their local particles.
    fn owned_pair_records(&self) -> OwnedPairs {
        let mut o = OwnedPairs::default();
        self.each_owned_pair_record(|rec| match rec {
            OwnedRecord::Bond(p, r) => o.bonds.push((p, r)),
            OwnedRecord::Contact(p, r) => o.contacts.push((p, r)),
            OwnedRecord::Plate(i, r) => o.plate_contacts.push((i, r)),
        });
        o
    }

    /// [`DistWorld::owned_pair_records`], each handed to `take` as it is made (bonds in
    /// bond order, then contacts, then plate contacts).
    fn each_owned_pair_record(&self, mut take: impl FnMut(OwnedRecord)) {
        let me = self.comm.rank() as u32;
        let d = self.local.data();
        let owned = |k: u32| self.owner[k as usize] == me;
        let global = |p: &[u32; 2]| [self.ids[p[0] as usize], self.ids[p[1] as usize]];
        let local = |p: &[u32; 2]| [p[0] as usize, p[1] as usize];
        for (b, p) in d.bonds.pairs.iter().enumerate() {
            if owned(p[0]) {
                let pair = global(p);
                let rec = BondRecord {
                    pair,
                    serial: self.serial[&pair],
                    props: d.bonds.props()[b],
                    load: d.bonds.load(b),
                    out: d.bonds.out[b],
                };
                take(OwnedRecord::Bond(local(p), rec));
            }
        }
        // A pair counts if it has history, or if it touches now, at the step's end
        // positions (the next step's force pass will find it touching): what the
        // whole world's measurements (contact strain energy, touching contacts) sum.
        let (x, r) = (&d.state.position, &d.model.radius);
        let c = &d.contacts;
        for (k, p) in c.pairs.iter().enumerate() {
            let (i, j) = (p[0] as usize, p[1] as usize);
            let touching = || r[i] + r[j] - (x[j] - x[i]).norm() > 0.0;
            if owned(p[0]) && (c.touching.touches(k) || touching()) {
                let rec = PairRecord {
                    pair: global(p),
                    history: c.history(k),
                    out: c.result(k),
                };
                take(OwnedRecord::Contact(local(p), rec));
            }
        }
        let c = &d.plate_contacts;
        for (k, p) in c.pairs.iter().enumerate() {
            let i = p[0] as usize;
            let touching = || {
                let plate = d.plates[p[1] as usize].view();
                r[i] - crate::engine::contact::sphere_plate(&x[i], &plate).1 > 0.0
            };
            if owned(p[0]) && (c.touching.touches(k) || touching()) {
                let rec = PairRecord {
                    pair: [self.ids[p[0] as usize], p[1]],
                    history: c.history(k),
                    out: c.result(k),
                };
                take(OwnedRecord::Plate(p[0] as usize, rec));
            }
        }
    }

    /// The whole world on rank 0 (`None` on the others): every particle, bond and
    /// touching contact from its owner, the failure log in the order one rank logs it
    /// (by step, then bond order). Its pair list is rebuilt at its first step; it
    /// steps, and checkpoints, as the world on one rank would. Collective.
    pub fn gather(&mut self) -> Result<Option<World>> {
        self.gather_onto_root(true)
    }

    /// The particles of the whole world on rank 0 (`None` on the others), with the
    /// plates and the failure log but no bonds or contacts: what a record measures
    /// (positions, velocities, kinetic energy, broken bonds), at a fraction of
    /// [`DistWorld::gather`]'s cost. Its pair source is a stateless BVH. Collective.
    pub fn gather_particles(&mut self) -> Result<Option<World>> {
        self.gather_onto_root(false)
    }

    /// What this rank owns as records: its particles and (`with_pairs`) the bonds and
    /// touching contacts whose first particle it owns, with the failures it logged.
    fn owned_part(&self, with_pairs: bool) -> Part {
        let me = self.comm.rank() as u32;
        let d = self.local.data();
        let mut part = Part::default();
        for k in (0..self.ids.len()).filter(|&k| self.owner[k] == me) {
            part.particles
                .push(ParticleRecord::of(d, k, self.ids[k], 0, true));
        }
        if with_pairs {
            let owned = self.owned_pair_records();
            part.bonds = owned.bonds.into_iter().map(|(_, r)| r).collect();
            part.contacts = owned.contacts.into_iter().map(|(_, r)| r).collect();
            part.plate_contacts = owned.plate_contacts.into_iter().map(|(_, r)| r).collect();
        }
        part.failures = self.failures.clone();
        part
    }

    /// The whole world's data without its particles: what every rank shares (the
    /// part's materials, plates, law, time step, time), the critical step over every
    /// rank, the contact durations over every rank and the failures logged before the
    /// split; [`parts::whole_data`] adds the ranks' records. Collective.
    fn shared_data(&mut self) -> WorldData {
        let critical = self.critical();
        let durations = self.contact_durations();
        let (mut data, _) = parts::local_data(self.local.data(), &Part::default());
        data.critical = critical;
        data.counters.contact_durations = durations;
        data.bonds.broken = self.prior_failures.clone();
        data
    }

    /// Every owned particle (and, `with_pairs`, every owned bond and touching contact)
    /// to rank 0, which makes the world of them.
    fn gather_onto_root(&mut self, with_pairs: bool) -> Result<Option<World>> {
        let t0 = Instant::now();
        let part = self.owned_part(with_pairs);
        let shared = self.shared_data();
        let mut send = vec![Vec::new(); self.comm.size()];
        send[0] = part.encode();
        let got = self.comm.exchange(send);
        if self.comm.rank() != 0 {
            self.gathers += t0.elapsed();
            return Ok(None);
        }
        let data = parts::whole_data(
            &shared,
            got.iter()
                .map(|b| Part::decode(b))
                .collect::<Result<Vec<_>>>()?,
            self.n_global,
        )?;
        let mut w = if with_pairs {
            self.local.respawn(data)
        } else {
            let n = data.model.len();
            let source = Box::new(crate::engine::pairs::BvhPairSource::new(vec![
                rapier3d::prelude::RigidBodyHandle::invalid();
                n
            ]));
            self.local.respawn_with(data, source)
        };
        w.set_sanity(self.sanity.clone())?;
        self.gathers += t0.elapsed();
        Ok(Some(w))
    }

    /// Writes a checkpoint of the whole world to `path` without gathering it: each
    /// rank writes what it owns to its own part file, and rank 0 then writes `path`,
    /// the manifest, with `kind` and the driver's state `extra` (encoded by
    /// [`checkpoint::encode_extra`]; read on rank 0 only). The format, and why a crash
    /// at any moment leaves a complete checkpoint, are in [`crate::engine::checkpoint`];
    /// [`load_checkpoint`] reads it back, bit for bit, for any number of ranks. Every
    /// rank returns the same error if any rank fails to write. Collective.
    pub fn save_checkpoint(&mut self, path: &Path, kind: &str, extra: &[u8]) -> Result<()> {
        let part = self.owned_part(true);
        let shared = self.shared_data();
        let (rank, ranks) = (self.comm.rank(), self.comm.size());
        let name = checkpoint::part_file_name(self.local.state().step, rank, ranks);
        let records = part.encode();
        drop(part);
        let written = checkpoint::write_part(path, name, &records);
        drop(records);
        let entry = postcard::to_stdvec(&written.as_ref().ok()).expect("a part entry encodes");
        let mut listed = Vec::with_capacity(ranks);
        let mut failed = None;
        for (r, b) in self.comm.all_gather(entry).iter().enumerate() {
            match postcard::from_bytes::<Option<checkpoint::PartFile>>(b) {
                Ok(Some(f)) => listed.push(f),
                _ => {
                    failed.get_or_insert(r);
                }
            }
        }
        if let Some(r) = failed {
            return Err(match written {
                Err(e) if r == rank => e,
                _ => DembondError::Other(format!(
                    "rank {r} could not write its part of the checkpoint {}",
                    path.display()
                )),
            });
        }
        let manifest = if rank == 0 {
            checkpoint::encode_manifest(&shared, kind, extra, &listed)
                .and_then(|bytes| checkpoint::write_manifest(path, &bytes, &listed))
        } else {
            Ok(())
        };
        // Every rank learns whether the manifest is there (and waits for it, so no
        // rank writes its next part before the stale ones are removed).
        let ok = agree(&mut self.comm, manifest.is_ok());
        match manifest {
            Err(e) => Err(e),
            Ok(()) if !ok => Err(DembondError::Other(format!(
                "rank 0 could not write the checkpoint {}",
                path.display()
            ))),
            Ok(()) => Ok(()),
        }
    }

    /// The lowest critical step any rank's part has seen (the whole world's at the
    /// split, lowered where a part's re-estimate at a rebuild found less), with its
    /// particle in global numbering; the lowest rank's where two are equal.
    ///
    /// A part's operator is the whole's restricted to its particles, less the springs
    /// to particles it does not hold, so its largest eigenvalue is at most the
    /// whole's: a part's estimate is never below the whole world's, and this is what
    /// one world would report only where the stiffest mode lies inside one part (the
    /// distributed estimate of docs/scaling.md is not built). Collective.
    pub fn critical(&mut self) -> CriticalStep {
        let mut w = Writer::default();
        let c = &self.critical;
        w.f64(c.critical_s);
        w.f64(c.gershgorin_s);
        w.u32(c.lanczos_iterations);
        w.u32(u32::try_from(c.particle).unwrap_or(u32::MAX));
        w.0.extend_from_slice(c.limit.as_bytes());
        let mut best: Option<CriticalStep> = None;
        for b in self.comm.all_gather(w.0) {
            let mut r = Reader::new(&b);
            let critical_s = r.f64();
            let c = CriticalStep {
                critical_s,
                gershgorin_s: r.f64(),
                lanczos_iterations: r.u32(),
                particle: r.u32() as usize,
                limit: String::from_utf8_lossy(&b[24..]).into_owned(),
            };
            if best.as_ref().is_none_or(|x| c.critical_s < x.critical_s) {
                best = Some(c);
            }
        }
        best.expect("at least one rank")
    }

    /// The durations of the contacts that ended, counted once each, as one world
    /// counts them: the split's counts, plus what each part counted since (the
    /// contacts whose first particle it owns). Collective.
    pub fn contact_durations(&mut self) -> ContactDurations {
        let at = self.durations_at_split.by_steps;
        let mine: Vec<u64> = self
            .local
            .counters()
            .contact_durations
            .by_steps
            .iter()
            .zip(&at)
            .map(|(c, a)| c - a)
            .collect();
        let since = self.comm.sum_u64s(&mine);
        let mut d = ContactDurations::default();
        for ((t, a), s) in d.by_steps.iter_mut().zip(&at).zip(since) {
            *t = a + s;
        }
        d
    }

    /// Rank 0's `decision`, on every rank. Collective.
    pub fn agree(&mut self, decision: bool) -> bool {
        agree(&mut self.comm, decision)
    }

    /// This rank's world, taken out of the split.
    pub fn into_local(self) -> World {
        self.local
    }

    /// Wall time per stage of this rank's worlds since the split.
    pub fn stage_seconds(&self) -> crate::engine::world::StageSeconds {
        let mut t = self.timers_before;
        add_timers(&mut t, self.local.timers());
        t.seconds()
    }

    /// Bond failures logged so far on every rank, and how many of them had their two
    /// particles on different ranks; the same on every rank. Collective.
    pub fn failure_counts(&mut self) -> (u64, u64) {
        let across = self.failures.iter().filter(|f| f.across_ranks).count();
        let sums = self
            .comm
            .sum_u64s(&[self.failures.len() as u64, across as u64]);
        (sums[0], sums[1])
    }

    /// Bonds broken in the whole world (those logged before the split included), as
    /// `world.bonds().broken.len()` of the world on one rank; the same on every rank.
    /// Collective: one sum of a count per rank.
    pub fn bonds_broken(&mut self) -> usize {
        let mine = (self.failures.len() + self.prior_failures.len()) as u64;
        self.comm.sum_u64s(&[mine])[0] as usize
    }

    /// Bonds broken in the whole world by mode, (tension, shear), as
    /// `world.bonds().broken_counts()` on one rank; the same on every rank.
    /// Collective: one sum of two counts per rank.
    pub fn broken_counts(&mut self) -> (usize, usize) {
        let logged = self.failures.iter().map(|f| &f.failure);
        let (tension, shear) =
            crate::engine::bond::count_by_mode(logged.chain(&self.prior_failures));
        let sums = self.comm.sum_u64s(&[tension as u64, shear as u64]);
        (sums[0] as usize, sums[1] as usize)
    }

    /// The positions of the whole world's particles `ids` (global indices, sorted,
    /// without repeats) on rank 0, in that order (`None` on the others): what a gauge
    /// reads, not the whole world ([`DistWorld::particle_rows`]'s positions).
    /// Collective: one gather to rank 0.
    pub fn positions_of(&mut self, ids: &[u32]) -> Result<Option<Vec<Vec3>>> {
        Ok(self
            .particle_rows(ids)?
            .map(|rows| rows.iter().map(|r| r.position).collect()))
    }

    /// Position, velocity, spin, force (as one rank's world holds them) and radius of
    /// the particles `ids` (global, ascending, distinct), from their owners, on rank 0
    /// (`None` on the others). Collective: one gather of 108 bytes per particle asked.
    pub fn particle_rows(&mut self, ids: &[u32]) -> Result<Option<Vec<ParticleRow>>> {
        let me = self.comm.rank() as u32;
        let mut w = Writer::default();
        for (k, g) in self.ids.iter().enumerate() {
            if self.owner[k] == me && ids.binary_search(g).is_ok() {
                let p = self.local.particle_row(k);
                w.u32(*g);
                for v in [p.position, p.velocity, p.angular_velocity, p.force] {
                    w.f64s(v.as_slice());
                }
                w.f64(p.radius);
            }
        }
        let mut send = vec![Vec::new(); self.comm.size()];
        send[0] = w.0;
        let got = self.comm.exchange(send);
        if me != 0 {
            return Ok(None);
        }
        let mut found: Vec<(u32, ParticleRow)> = Vec::with_capacity(ids.len());
        for b in &got {
            let mut r = Reader::new(b);
            while !r.done() {
                let g = r.u32();
                let mut v = || Vec3::new(r.f64(), r.f64(), r.f64());
                let (position, velocity, angular_velocity, force) = (v(), v(), v(), v());
                found.push((
                    g,
                    ParticleRow {
                        position,
                        velocity,
                        angular_velocity,
                        force,
                        radius: r.f64(),
                    },
                ));
            }
        }
        found.sort_unstable_by_key(|f| f.0);
        if found.len() != ids.len() || found.iter().zip(ids).any(|(f, g)| f.0 != *g) {
            return Err(DembondError::Other(format!(
                "gathered {} of the {} particles asked for",
                found.len(),
                ids.len()
            )));
        }
        Ok(Some(found.into_iter().map(|f| f.1).collect()))
    }

    /// For each pair `[i, j]` of `pairs` (global, `i < j`): the force on `j` of its
    /// contact (zero if it does not touch) and of its bond (`None` without one), as one
    /// rank's world holds them; from the owner of `i`, on rank 0 (`None` on the
    /// others). Collective: one gather of at most 57 bytes per pair asked.
    pub fn pair_forces(&mut self, pairs: &[[u32; 2]]) -> Result<Option<Vec<PairForces>>> {
        let me = self.comm.rank() as u32;
        let mut w = Writer::default();
        for (n, &[gi, gj]) in pairs.iter().enumerate() {
            let Ok(i) = self.ids.binary_search(&gi) else {
                continue;
            };
            if self.owner[i] != me {
                continue;
            }
            // A partner this rank does not hold is neither bonded nor touching.
            let f = match self.ids.binary_search(&gj) {
                Ok(j) => self.local.pair_forces([i as u32, j as u32]),
                Err(_) => PairForces {
                    contact: Vec3::zeros(),
                    bond: None,
                },
            };
            w.u32(n as u32);
            w.f64s(f.contact.as_slice());
            w.u8(f.bond.is_some() as u8);
            if let Some(b) = f.bond {
                w.f64s(b.as_slice());
            }
        }
        let mut send = vec![Vec::new(); self.comm.size()];
        send[0] = w.0;
        let got = self.comm.exchange(send);
        if me != 0 {
            return Ok(None);
        }
        let mut found: Vec<Option<PairForces>> = vec![None; pairs.len()];
        for b in &got {
            let mut r = Reader::new(b);
            while !r.done() {
                let n = r.u32() as usize;
                let contact = Vec3::new(r.f64(), r.f64(), r.f64());
                let bond = (r.u8() != 0).then(|| Vec3::new(r.f64(), r.f64(), r.f64()));
                found[n] = Some(PairForces { contact, bond });
            }
        }
        found
            .into_iter()
            .collect::<Option<Vec<_>>>()
            .map(Some)
            .ok_or_else(|| DembondError::Other("a pair asked for has no owner".into()))
    }

    /// Intact bonds in the whole world, as `world.bonds().len()` on one rank; the same
    /// on every rank. Collective: one gather of a number per rank.
    pub fn bonds_intact(&mut self) -> usize {
        let me = self.comm.rank() as u32;
        let b = &self.local.data().bonds;
        let mine = b
            .pairs
            .iter()
            .filter(|p| self.owner[p[0] as usize] == me)
            .count();
        let mut w = Writer::default();
        w.f64(mine as f64);
        self.comm
            .all_gather(w.0)
            .iter()
            .map(|b| Reader::new(b).f64() as usize)
            .sum()
    }

    /// Kinetic energy of the whole world (J), with the bits of
    /// `world.energies().kinetic_j()` on one rank: each rank's exact sums of ½ m v²
    /// and ½ I ω² over the particles it owns, merged
    /// ([`crate::engine::exact_sum::ExactSum`]: the same bits in any order).
    /// Collective: one all-gather of a few hundred bytes per rank.
    pub fn kinetic_energy_j(&mut self) -> f64 {
        let me = self.comm.rank() as u32;
        let mine = self.local.particle_sums_where(|k| self.owner[k] == me);
        self.merged_over_ranks(&mine).energies(0.0).kinetic_j()
    }

    /// The whole world's energies, with the bits of `world.energies()` on one rank:
    /// each rank's exact sums over the particles it owns and the bonds and contacts
    /// whose first particle it owns, merged. Collective: one all-gather of under
    /// 3 KB per rank.
    pub fn energies(&mut self) -> Energies {
        let me = self.comm.rank() as u32;
        let mine = self.local.energy_sums_where(|k| self.owner[k] == me);
        self.merged_over_ranks(&mine)
            .energies(self.local.data().plate_work_j)
    }

    /// Every rank's `mine`, merged (the same on every rank, in any order). Collective.
    fn merged_over_ranks(&mut self, mine: &EnergySums) -> EnergySums {
        let mut all = EnergySums::default();
        for b in self.comm.all_gather(mine.to_bytes()) {
            all.merge(&EnergySums::from_bytes(&b).expect("a rank's energy sums"));
        }
        all
    }

    /// Largest max(σ/σ̄c, τ/τ̄c) over the whole world's intact bonds (0 with none), as
    /// on one rank (a maximum is the same in any order); the same on every rank.
    /// Collective: one gather of a number per rank.
    pub fn max_bond_stress_ratio(&mut self) -> f64 {
        let me = self.comm.rank() as u32;
        let b = &self.local.data().bonds;
        let mine = b
            .props()
            .iter()
            .zip(b.loads())
            .zip(&b.pairs)
            .filter(|(_, p)| self.owner[p[0] as usize] == me)
            .map(|((p, l), _)| crate::engine::bond::stress_ratio(p, &l))
            .fold(0.0, f64::max);
        let mut w = Writer::default();
        w.f64(mine);
        self.comm
            .all_gather(w.0)
            .iter()
            .map(|b| Reader::new(b).f64())
            .fold(0.0, f64::max)
    }

    /// This rank's pair-list updates since the start, over every local world it has
    /// had.
    pub fn pair_list_updates(&self) -> PairListUpdates {
        self.updates_before + self.local.pair_list_updates()
    }

    /// Every rank's pair-list updates added up (each rank rebuilds its own lists).
    /// Collective.
    pub fn pair_list_updates_over_ranks(&mut self) -> PairListUpdates {
        let u = self.pair_list_updates();
        let t = self
            .comm
            .sum_u64s(&[u.full, u.partial, u.refreshed_particles]);
        PairListUpdates {
            full: t[0],
            partial: t[1],
            refreshed_particles: t[2],
        }
    }

    /// Ranks this one exchanges ghosts with each step.
    pub fn ghost_peers(&self) -> usize {
        let me = self.comm.rank();
        (0..self.comm.size())
            .filter(|&r| r != me && !(self.sends[r].is_empty() && self.recvs[r].is_empty()))
            .count()
    }

    /// Every rank's load (on every rank, in rank order). Collective.
    pub fn balance(&mut self) -> Vec<RankLoad> {
        let me = self.comm.rank() as u32;
        let owned = self.owner.iter().filter(|&&o| o == me).count();
        let s = self.stage_seconds();
        let slab = self.placement.extent(me as usize, self.opts.axis);
        let mut w = Writer::default();
        w.f64s(&[
            owned as f64,
            (self.ids.len() - owned) as f64,
            self.local.contacts().pairs.len() as f64,
            self.local.bonds().len() as f64,
            self.ghost_peers() as f64,
            slab[0],
            slab[1],
            s.pairs,
            s.critical_step,
            s.bonds,
            s.contacts,
            s.gather,
            s.integrate,
            s.failures,
            self.exchange.as_secs_f64(),
            self.redistribute.as_secs_f64(),
            self.gathers.as_secs_f64(),
            self.redistributions as f64,
        ]);
        let u = self.pair_list_updates();
        w.f64s(&[
            u.full as f64,
            u.partial as f64,
            u.refreshed_particles as f64,
            self.overlapped_steps as f64,
        ]);
        self.comm
            .all_gather(w.0)
            .iter()
            .enumerate()
            .map(|(rank, buf)| {
                let mut r = Reader::new(buf);
                let mut f = || r.f64();
                RankLoad {
                    rank,
                    owned: f() as usize,
                    ghosts: f() as usize,
                    pairs: f() as usize,
                    bonds: f() as usize,
                    ghost_peers: f() as usize,
                    slab_m: [f(), f()],
                    stage_s: crate::engine::world::StageSeconds {
                        pairs: f(),
                        critical_step: f(),
                        bonds: f(),
                        contacts: f(),
                        gather: f(),
                        integrate: f(),
                        failures: f(),
                    },
                    exchange_s: f(),
                    redistribute_s: f(),
                    gather_s: f(),
                    redistributions: f() as u64,
                    pair_list_updates: PairListUpdates {
                        full: f() as u64,
                        partial: f() as u64,
                        refreshed_particles: f() as u64,
                    },
                    overlapped_steps: f() as u64,
                }
            })
            .collect()
    }
}

/// Writes each ghost's state, each `(rank, length)` of `peers` with its buffer of
/// `got`, in the order its owner sends them (`recvs`); its orientation too where
/// orientations are integrated (`turns`).
fn write_ghosts(
    st: &mut crate::engine::state::State,
    me: u32,
    recvs: &[Vec<u32>],
    turns: bool,
    peers: &[(usize, usize)],
    got: &[Vec<u8>],
) -> Result<()> {
    for (&(from, _), buf) in peers.iter().zip(got) {
        let mut r = Reader::new(buf);
        for &k in &recvs[from] {
            let k = k as usize;
            st.position[k] = Vec3::new(r.f64(), r.f64(), r.f64());
            st.velocity[k] = Vec3::new(r.f64(), r.f64(), r.f64());
            st.angular_velocity[k] = Vec3::new(r.f64(), r.f64(), r.f64());
            if turns {
                // The quaternion's coordinates as stored, (i, j, k, w).
                let q = nalgebra::Vector4::new(r.f64(), r.f64(), r.f64(), r.f64());
                st.orientation[k] = nalgebra::UnitQuaternion::new_unchecked(q.into());
            }
        }
        if !r.done() {
            return Err(DembondError::Other(format!(
                "rank {me}: rank {from}'s ghost update has the wrong length"
            )));
        }
    }
    Ok(())
}

/// The state of the particles `ks` as a ghost update carries it: position,
/// velocity, spin and, where orientations are integrated (`turns`), orientation.
fn ghosts_of(s: &crate::engine::state::State, ks: &[u32], turns: bool, w: &mut Writer) {
    for &k in ks {
        let k = k as usize;
        // The nine numbers every ghost sends, as one append.
        let mut b = [0u8; 72];
        let nine = s.position[k]
            .iter()
            .chain(s.velocity[k].iter())
            .chain(s.angular_velocity[k].iter());
        for (slot, x) in b.chunks_exact_mut(8).zip(nine) {
            slot.copy_from_slice(&x.to_le_bytes());
        }
        w.0.extend_from_slice(&b);
        if turns {
            w.f64s(s.orientation[k].as_ref().coords.as_slice());
        }
    }
}

/// Every rank's header, in rank order: whether any failed, the largest squared
/// drift, and the energy-check terms summed in rank order.
fn read_headers(headers: &[Vec<u8>]) -> (bool, f64, [f64; 3]) {
    let mut peer_failed = false;
    let mut drift2: f64 = 0.0;
    let mut sums = [0.0; 3];
    for buf in headers {
        let mut r = Reader::new(buf);
        if r.u8() != 0 {
            peer_failed = true;
        }
        drift2 = drift2.max(r.f64());
        for s in &mut sums {
            *s += r.f64();
        }
    }
    (peer_failed, drift2, sums)
}

/// What a ghost update brought: every rank's header and plate entries, in rank order,
/// and the ghosts' buffers with their ranks and lengths.
type Arrived = (
    Vec<Vec<u8>>,
    Vec<(usize, usize)>,
    Vec<Vec<u8>>,
    Vec<Vec<u8>>,
);

/// What came of [`DistWorld::messages_to_all`] from every other rank (`got`, in rank
/// order without this one), with this rank's own `header` and plate `entries` put in
/// its place: every rank's header and plate entries in rank order, and the ghosts'
/// buffers with their ranks and lengths.
fn read_messages_from_all(
    me: u32,
    recvs: &[Vec<u32>],
    turns: bool,
    header: Vec<u8>,
    entries: Vec<u8>,
    got: Vec<Vec<u8>>,
) -> Result<Arrived> {
    let mut headers = Vec::with_capacity(recvs.len());
    let mut plates = Vec::with_capacity(recvs.len());
    let mut ghosts = Vec::with_capacity(got.len());
    let mut peers = Vec::with_capacity(got.len());
    let mut got = got.into_iter();
    let mut own = Some((header, entries));
    for (r, ks) in recvs.iter().enumerate() {
        if r as u32 == me {
            let (h, e) = own.take().expect("one own header");
            headers.push(h);
            plates.push(e);
            continue;
        }
        let mut b = got.next().expect("one message from each other rank");
        let short = |b: &[u8]| {
            DembondError::Other(format!(
                "rank {me}: rank {r}'s ghost update is too short ({} bytes)",
                b.len()
            ))
        };
        if b.len() < GHOST_HEADER_BYTES + 4 {
            return Err(short(&b));
        }
        let n = u32::from_le_bytes(
            b[GHOST_HEADER_BYTES..GHOST_HEADER_BYTES + 4]
                .try_into()
                .expect("4 bytes"),
        ) as usize;
        if b.len() < GHOST_HEADER_BYTES + 4 + n {
            return Err(short(&b));
        }
        let rest = b.split_off(GHOST_HEADER_BYTES + 4 + n);
        if rest.len() != ghost_bytes(turns) * ks.len() {
            return Err(DembondError::Other(format!(
                "rank {me}: rank {r}'s ghost update has the wrong length"
            )));
        }
        plates.push(b[GHOST_HEADER_BYTES + 4..].to_vec());
        b.truncate(GHOST_HEADER_BYTES);
        headers.push(b);
        peers.push((r, rest.len()));
        ghosts.push(rest);
    }
    Ok((headers, peers, ghosts, plates))
}

/// The ranks whose messages come to this one in an update posted with its header
/// all-gathered ([`DistWorld::post_update`]): those whose particles it holds as ghosts
/// (the plate entries come in an all-gather). `headers`: every rank's, in rank order,
/// each the ghost header and the entries' length (checked here).
fn senders(me: u32, recvs: &[Vec<u32>], headers: &[Vec<u8>]) -> Result<Vec<usize>> {
    let mut from = Vec::new();
    for (r, (ks, h)) in recvs.iter().zip(headers).enumerate() {
        if h.len() != GHOST_HEADER_BYTES + 4 {
            return Err(DembondError::Other(format!(
                "rank {me}: rank {r}'s ghost update header has {} bytes, not {}",
                h.len(),
                GHOST_HEADER_BYTES + 4
            )));
        }
        if r as u32 != me && !ks.is_empty() {
            from.push(r);
        }
    }
    Ok(from)
}

/// `header` followed by the length of the plate `entries` (what a receiver reads to
/// split entries from ghosts).
fn with_entries_len(header: &[u8], entries: &[u8]) -> Vec<u8> {
    let mut w = Writer(Vec::with_capacity(header.len() + 4));
    w.0.extend_from_slice(header);
    w.u32(u32::try_from(entries.len()).expect("plate entries under 4 GiB"));
    w.0
}

/// The plate entries' length a gathered header announces.
fn entries_len(h: &[u8]) -> usize {
    u32::from_le_bytes(
        h[GHOST_HEADER_BYTES..GHOST_HEADER_BYTES + 4]
            .try_into()
            .expect("4 bytes"),
    ) as usize
}

/// What came of an update posted with its header all-gathered ([`senders`]): the
/// headers (the entries' length taken off), every rank's plate entries in rank order
/// (`plates`, as all-gathered, each checked against its header), and the ghosts'
/// buffers with their ranks and lengths.
fn read_messages_with_headers(
    me: u32,
    recvs: &[Vec<u32>],
    turns: bool,
    mut headers: Vec<Vec<u8>>,
    plates: Vec<Vec<u8>>,
    from: &[usize],
    got: Vec<Vec<u8>>,
) -> Result<Arrived> {
    for (r, (h, e)) in headers.iter().zip(&plates).enumerate() {
        if e.len() != entries_len(h) {
            return Err(DembondError::Other(format!(
                "rank {me}: rank {r}'s plate entries have {} bytes, its header says {}",
                e.len(),
                entries_len(h)
            )));
        }
    }
    let mut ghosts = Vec::with_capacity(got.len());
    let mut peers = Vec::with_capacity(got.len());
    for (&r, b) in from.iter().zip(got) {
        let want = ghost_bytes(turns) * recvs[r].len();
        if b.len() != want {
            return Err(DembondError::Other(format!(
                "rank {me}: rank {r}'s ghost update has {} bytes, not {want}",
                b.len()
            )));
        }
        peers.push((r, b.len()));
        ghosts.push(b);
    }
    for h in &mut headers {
        h.truncate(GHOST_HEADER_BYTES);
    }
    Ok((headers, peers, ghosts, plates))
}

/// Loads a checkpoint of either kind (see [`crate::engine::checkpoint`]): one file
/// with the whole world ([`World::save_checkpoint`]), or a split run's manifest and
/// its part files ([`DistWorld::save_checkpoint`], written on any number of ranks),
/// put together into the whole world. Either way the world continues bit for bit as
/// the run that wrote it, on one rank or split again over any number.
pub fn load_checkpoint(path: impl AsRef<Path>) -> Result<World> {
    let path = path.as_ref();
    let (data, _) = whole_data(path, None)?;
    checkpoint::assemble_listing(path, data, PairSourceKind::Rapier)
}

/// [`load_checkpoint`] of a checkpoint written with `kind`, with the driver's state;
/// the world lists its pairs with the source `source_of` reads off that state (made
/// once: a world loaded for a grid run never holds rapier's bodies).
pub fn load_checkpoint_with<T: serde::de::DeserializeOwned>(
    path: impl AsRef<Path>,
    kind: &str,
    source_of: impl FnOnce(&T) -> PairSourceKind,
) -> Result<(World, T)> {
    let path = path.as_ref();
    let (data, extra) = whole_data(path, Some(kind))?;
    let state: T = checkpoint::decode_extra(path, &extra)?;
    let w = checkpoint::assemble_listing(path, data, source_of(&state))?;
    Ok((w, state))
}

/// [`load_split_with`] of a checkpoint with no driver state (a world's own,
/// [`crate::engine::checkpoint::KIND_WORLD`]).
pub fn load_split<C: Comm>(
    path: impl AsRef<Path>,
    comm: C,
    opts: DistOptions,
) -> Result<DistWorld<C>> {
    let path = path.as_ref();
    let (d, ()) = split_from(
        path,
        None,
        comm,
        opts,
        |_: &()| PairSourceKind::Rapier,
        |_, _: &()| Ok(()),
    )?;
    Ok(d)
}

/// The checkpoint at `path`, of `kind`, split over the ranks of `comm`, with the
/// driver's state; every part lists its pairs with the source `source_of` reads off
/// that state; `prepare` runs on each rank's first world with that state (the
/// checks the driver sets) before the split (on a one-file checkpoint, on rank 0's
/// whole world, whose settings the others' parts then take).
///
/// Rank 0 reads the envelope and hands every rank the driver's state (and a split
/// run's manifest). A split run's checkpoint is read part by part: rank r reads the
/// part files r, r + N, … (of N ranks) and the particles its bonds and contacts need
/// from the others' files, and the records then move to their new ranks as at a
/// redistribution. No rank holds the whole world: its peak is its own share of the
/// files plus its part. A one-file checkpoint is read whole on rank 0 alone and handed
/// out ([`DistWorld::from_root`]). Either way the run continues with the bits of
/// [`load_checkpoint_with`] followed by [`DistWorld::new`] (the cuts may differ: they
/// weigh only the bonds and contacts each rank read). Collective: where one rank
/// cannot read its share, every rank returns an error.
pub fn load_split_with<T: serde::de::DeserializeOwned, C: Comm>(
    path: impl AsRef<Path>,
    kind: &str,
    comm: C,
    opts: DistOptions,
    source_of: impl FnOnce(&T) -> PairSourceKind,
    prepare: impl FnOnce(&mut World, &T) -> Result<()>,
) -> Result<(DistWorld<C>, T)> {
    split_from(path.as_ref(), Some(kind), comm, opts, source_of, prepare)
}

/// [`load_split_with`], the kind optional (none: no driver state is decoded).
fn split_from<T: serde::de::DeserializeOwned, C: Comm>(
    path: &Path,
    kind: Option<&str>,
    mut comm: C,
    opts: DistOptions,
    source_of: impl FnOnce(&T) -> PairSourceKind,
    prepare: impl FnOnce(&mut World, &T) -> Result<()>,
) -> Result<(DistWorld<C>, T)> {
    check_options(&opts)?;
    // Rank 0 reads the envelope. A split run's (its manifest: a few kilobytes, the
    // part files listed) goes to every rank; a one-file checkpoint's world stays on
    // rank 0, which hands the others their parts of it: no other rank reads or holds
    // the whole.
    let me = comm.rank();
    let read = (me == 0)
        .then(|| checkpoint::read(path).and_then(|b| checkpoint::decode_envelope(path, &b, kind)));
    let (whole, head) = match read {
        Some(Ok(d)) if d.parts.is_empty() => (
            Some(d.world),
            Some(ResumeHead {
                manifest: None,
                parts: Vec::new(),
                extra: d.extra,
            }),
        ),
        Some(Ok(d)) => (
            None,
            Some(ResumeHead {
                manifest: Some(d.world),
                parts: d.parts,
                extra: d.extra,
            }),
        ),
        Some(Err(e)) => {
            let _ = share::<C, ResumeHead>(&mut comm, None);
            return Err(e);
        }
        None => (None, None),
    };
    let head = share(&mut comm, head).map_err(|_| {
        DembondError::Other(format!(
            "rank {me}: rank 0 could not read the checkpoint {}",
            path.display()
        ))
    })?;
    // Every rank decodes the same bytes, so every rank refuses alike.
    let extra: T = match kind {
        Some(_) => checkpoint::decode_extra(path, &head.extra)?,
        None => checkpoint::decode_extra(path, &[])?,
    };
    let listing = source_of(&extra);
    let Some(manifest) = head.manifest else {
        // One file: the whole world on rank 0, handed out.
        let world = whole
            .map(|data| {
                let mut w = checkpoint::assemble_listing(path, data, listing)?;
                prepare(&mut w, &extra)?;
                Ok(w)
            })
            .transpose();
        return Ok((DistWorld::from_root(world, comm, opts)?, extra));
    };
    let d = checkpoint::Decoded {
        world: manifest,
        extra: head.extra,
        parts: head.parts,
    };
    let size = comm.size();
    // This rank's share of the part files.
    let mine = (me..d.parts.len())
        .step_by(size)
        .map(|k| read_part_records(path, &d.parts[k]))
        .collect::<Result<Vec<Part>>>();
    let mut mine = Part::merge(ready_everywhere(&mut comm, mine)?);
    let owned = mine.particles.len();
    // The particles this share's bonds and contacts name that other files hold: asked
    // of every rank, sent by the one that read them (as copies, not its own).
    let held = |id: u32, p: &Part| p.particles.binary_search_by_key(&id, |r| r.id).is_ok();
    let mut wanted: Vec<u32> = mine
        .bonds
        .iter()
        .map(|b| b.pair)
        .chain(mine.contacts.iter().map(|c| c.pair))
        .flatten()
        .filter(|&id| !held(id, &mine))
        .collect();
    wanted.sort_unstable();
    wanted.dedup();
    let mut w = Writer::default();
    for &id in &wanted {
        w.u32(id);
    }
    let asked = comm.all_gather(w.0);
    let answers = asked
        .iter()
        .enumerate()
        .map(|(r, ids)| {
            let mut copies = Part::default();
            if r != me {
                let mut rd = Reader::new(ids);
                while !rd.done() {
                    let id = rd.u32();
                    if let Ok(k) = mine.particles.binary_search_by_key(&id, |p| p.id) {
                        let mut c = mine.particles[k].clone();
                        c.from_owner = false;
                        copies.particles.push(c);
                    }
                }
            }
            copies.encode()
        })
        .collect();
    let got = comm.exchange(answers);
    let mut parts = vec![std::mem::take(&mut mine)];
    for b in &got {
        parts.push(Part::decode(b)?);
    }
    let failures = std::mem::take(&mut parts[0].failures);
    let merged = Part::merge(parts);
    let missing = wanted.iter().find(|&&id| !held(id, &merged));
    let world = match missing {
        Some(id) => Err(DembondError::Checkpoint {
            path: path.to_path_buf(),
            problem: format!("particle {id} of a bond or contact is in no part file"),
        }),
        None => Ok(()),
    }
    .and_then(|()| {
        let (data, ids) = parts::local_data(&d.world, &merged);
        let mut w = checkpoint::assemble_listing(path, data, listing)?;
        prepare(&mut w, &extra)?;
        Ok((w, ids))
    });
    let (world, ids) = ready_everywhere(&mut comm, world)?;
    // This rank owns what it read; the copies are the others'.
    let me32 = me as u32;
    let owner = merged
        .particles
        .iter()
        .map(|p| if p.from_owner { me32 } else { u32::MAX })
        .collect();
    let serial = merged.bonds.iter().map(|b| (b.pair, b.serial)).collect();
    // The failures logged before the split are in the manifest's world, kept by rank
    // 0 as at a split; those the parts logged stay with the rank that read them.
    let prior_failures = if me == 0 {
        d.world.bonds.broken.clone()
    } else {
        Vec::new()
    };
    let n_global = comm.sum_u64s(&[owned as u64])[0] as usize;
    // The skin from the whole world's largest radius, as every rank's copy gives it.
    let r_max = comm
        .all_gather_same_len(largest_radius_m(&world).to_le_bytes().to_vec())
        .iter()
        .map(|b| f64::from_le_bytes(b[..8].try_into().expect("8 bytes")))
        .fold(0.0f64, f64::max);
    let skin_d_m = opts
        .decomposition_skin_m
        .unwrap_or_else(|| decomposition_skin_m(world.skin_m(), r_max));
    let d = DistWorld::start(
        world,
        comm,
        opts,
        Start {
            ids,
            owner,
            serial,
            failures,
            prior_failures,
            n_global,
            skin_d_m,
        },
    )?;
    Ok((d, extra))
}

/// What rank 0 hands the others of a checkpoint it read ([`load_split_with`]): a split
/// run's manifest world and part files, or nothing of a one-file checkpoint's world
/// (rank 0 hands out its parts); the driver's state, still encoded, either way.
#[derive(Serialize, serde::Deserialize)]
struct ResumeHead {
    manifest: Option<WorldData>,
    parts: Vec<checkpoint::PartFile>,
    extra: Vec<u8>,
}

/// `r` on this rank, once every rank says whether its own is ready: an error on
/// every rank if one is not (this rank's own, or one naming the first rank that is
/// not). Collective.
fn ready_everywhere<T, C: Comm>(comm: &mut C, r: Result<T>) -> Result<T> {
    let unready = first_unready(comm, r.is_ok());
    let v = r?;
    match unready {
        Some(k) => Err(DembondError::Other(format!(
            "rank {}: rank {k} could not read its share of the checkpoint",
            comm.rank()
        ))),
        None => Ok(v),
    }
}

/// The records of part file `f` of the checkpoint at `path`, checked against the
/// manifest ([`checkpoint::read_part`]) and decoded; errors name the file.
fn read_part_records(path: &Path, f: &checkpoint::PartFile) -> Result<Part> {
    let bytes = checkpoint::read_part(path, f)?;
    Part::decode(&bytes).map_err(|e| DembondError::Checkpoint {
        path: checkpoint::parts_dir(path).join(&f.name),
        problem: e.to_string(),
    })
}

/// The whole world's data of the checkpoint at `path` (of `kind`, if given): a
/// one-file checkpoint's, or a split run's put together from its part files; and the
/// driver's state still encoded.
fn whole_data(path: &Path, kind: Option<&str>) -> Result<(WorldData, Vec<u8>)> {
    let d = checkpoint::decode_envelope(path, &checkpoint::read(path)?, kind)?;
    let data = if d.parts.is_empty() {
        d.world
    } else {
        let mut records = Vec::with_capacity(d.parts.len());
        let mut n = 0;
        for f in &d.parts {
            let part = read_part_records(path, f)?;
            n += part.particles.len();
            records.push(part);
        }
        parts::whole_data(&d.world, records, n).map_err(|e| DembondError::Checkpoint {
            path: path.to_path_buf(),
            problem: e.to_string(),
        })?
    };
    Ok((data, d.extra))
}

/// `v` in the messages' format (postcard); an error names `what` the message carries.
fn encode<T: serde::Serialize>(v: &T, what: &str) -> Result<Vec<u8>> {
    postcard::to_allocvec(v).map_err(|e| DembondError::Other(format!("{what}: {e}")))
}

/// A value of a message ([`encode`]); an error names `what` the message carries.
fn decode<T: serde::de::DeserializeOwned>(b: &[u8], what: &str) -> Result<T> {
    postcard::from_bytes(b).map_err(|e| DembondError::Other(format!("{what}: {e}")))
}

/// Hands `parts[r]` to rank `r` and returns the parts every rank handed this one (its
/// own first): point to point, from the ranks with something for it only, which say
/// whom they send to in one small all-gather (a redistribution's parts go to the
/// neighbours, and an all-to-all over every rank cost O(P) mostly empty messages a
/// rank). The parts are merged by sorting ([`Part::merge`]), so which arrive, and in
/// what order, does not change the bits. Collective.
fn send_parts<C: Comm>(comm: &mut C, parts: Vec<Part>) -> Result<Vec<Part>> {
    let me = comm.rank();
    let mut received = Vec::new();
    let mut send = Vec::new();
    let mut to = Writer::default();
    for (r, p) in parts.into_iter().enumerate() {
        if r == me {
            received.push(p);
        } else if !p.is_empty() {
            to.u32(r as u32);
            send.push((r, p.encode()));
        }
    }
    let from: Vec<usize> = comm
        .all_gather(to.0)
        .iter()
        .enumerate()
        .filter(|(_, b)| {
            let mut r = Reader::new(b);
            std::iter::from_fn(|| (!r.done()).then(|| r.u32())).any(|t| t as usize == me)
        })
        .map(|(r, _)| r)
        .collect();
    for b in comm.exchange_with_any_len(send, &from) {
        received.push(Part::decode(&b)?);
    }
    Ok(received)
}

/// Rank 0's `value` on every rank of `comm` (read on rank 0 only). Rank 0 takes part
/// in the gather even when its value does not encode, so that no rank waits for it: a
/// first byte says whether the value follows, and every rank returns an error where it
/// does not. Collective.
pub fn share<C: Comm, T: serde::Serialize + serde::de::DeserializeOwned>(
    comm: &mut C,
    value: Option<T>,
) -> Result<T> {
    let rank0 = comm.rank() == 0;
    let encoded = match &value {
        Some(v) if rank0 => encode(v, "sharing a value"),
        _ => Ok(Vec::new()),
    };
    let mine = match &encoded {
        Ok(b) => [&[1u8][..], b].concat(),
        Err(_) => vec![0u8],
    };
    let got = comm.all_gather(mine);
    encoded?;
    match value {
        Some(v) if rank0 => Ok(v),
        _ => match got[0].split_first() {
            Some((1, b)) => decode(b, "a value from rank 0"),
            _ => Err(DembondError::Other(
                "rank 0 could not share a value with the other ranks".into(),
            )),
        },
    }
}

/// A path as the OS holds its bytes (Unix; elsewhere its UTF-8 form) in what the ranks
/// share ([`share`]), so that any folder name goes through: serde's own `PathBuf`
/// refuses a name that is not UTF-8. For a field, `#[serde(with = "os_path")]`.
pub mod os_path {
    use serde::{Deserialize, Deserializer, Serializer};
    use std::path::{Path, PathBuf};

    /// Writes `p`'s bytes.
    pub fn serialize<S: Serializer>(p: &Path, s: S) -> Result<S::Ok, S::Error> {
        #[cfg(unix)]
        let bytes = std::os::unix::ffi::OsStrExt::as_bytes(p.as_os_str()).to_vec();
        #[cfg(not(unix))]
        let bytes = p.to_string_lossy().into_owned().into_bytes();
        s.collect_seq(&bytes)
    }

    /// Reads a path written by [`serialize`].
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<PathBuf, D::Error> {
        let bytes = <Vec<u8>>::deserialize(d)?;
        #[cfg(unix)]
        let p =
            PathBuf::from(<std::ffi::OsString as std::os::unix::ffi::OsStringExt>::from_vec(bytes));
        #[cfg(not(unix))]
        let p = PathBuf::from(String::from_utf8_lossy(&bytes).into_owned());
        Ok(p)
    }
}

/// A [`share`]d path, its bytes as the OS holds them ([`os_path`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SharedPath(#[serde(with = "os_path")] pub std::path::PathBuf);

/// Rank 0's `decision`, on every rank of `comm`. Collective.
pub fn agree<C: Comm>(comm: &mut C, decision: bool) -> bool {
    comm.all_gather(vec![decision as u8])[0] == [1]
}

/// The first rank (in rank order) whose `ready` is false, on every rank: how a run's
/// ranks learn that one of them could not start it (its outputs, its copy of the
/// world). Collective.
pub fn first_unready<C: Comm>(comm: &mut C, ready: bool) -> Option<usize> {
    comm.all_gather(vec![ready as u8])
        .iter()
        .position(|b| b[..] != [1])
}

/// One record of [`DistWorld::each_owned_pair_record`], with its local particles.
enum OwnedRecord {
    Bond([usize; 2], BondRecord),
    Contact([usize; 2], PairRecord),
    Plate(usize, PairRecord),
}

/// What [`DistWorld::owned_pair_records`] finds.
#[derive(Default)]
struct OwnedPairs {
    bonds: Vec<([usize; 2], BondRecord)>,
    contacts: Vec<([usize; 2], PairRecord)>,
    plate_contacts: Vec<(usize, PairRecord)>,
}

/// The ranks a pair's records go to: its particles' owners, once each.
fn dests(a: u32, b: u32) -> impl Iterator<Item = u32> {
    std::iter::once(a).chain((b != a).then_some(b))
}

/// Hands `rec` to `give` for each rank of [`dests`]`(a, b)`: a clone to the first of
/// two, the record itself to the last.
fn to_dests<R: Clone>(a: u32, b: u32, rec: R, mut give: impl FnMut(u32, R)) {
    if a != b {
        give(a, rec.clone());
    }
    give(b, rec);
}

fn add_timers(sum: &mut StageTimers, t: &StageTimers) {
    sum.pairs += t.pairs;
    sum.critical_step += t.critical_step;
    sum.bonds += t.bonds;
    sum.contacts += t.contacts;
    sum.gather += t.gather;
    sum.integrate += t.integrate;
    sum.failures += t.failures;
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    /// Rank 0's path reaches every rank with its bytes, a name that is not UTF-8 too
    /// (serde's `PathBuf` refuses one), and a value rank 0 cannot encode gives every
    /// rank an error instead of leaving them waiting.
    #[cfg(unix)]
    #[test]
    fn rank_zeros_path_reaches_every_rank_with_its_bytes() {
        use std::os::unix::ffi::OsStringExt;
        let name = PathBuf::from(std::ffi::OsString::from_vec(b"out-\xff\xfe".to_vec()));
        assert!(name.to_str().is_none(), "the name is not UTF-8");
        std::thread::scope(|sc| {
            let hs: Vec<_> = ThreadComm::group(3)
                .into_iter()
                .map(|mut c| {
                    let name = name.clone();
                    sc.spawn(move || {
                        let mine = (c.rank() == 0).then(|| SharedPath(name.clone()));
                        let got = share(&mut c, mine).unwrap();
                        assert_eq!(got.0, name, "rank {}", c.rank());
                        // serde's own form of the same path does not encode on rank 0.
                        let raw = (c.rank() == 0).then(|| name.clone());
                        assert!(share(&mut c, raw).is_err(), "rank {}", c.rank());
                    })
                })
                .collect();
            for h in hs {
                h.join().unwrap();
            }
        });
    }
}
