//! One step of a [`World`] (the order is in [`super`]), and the checks around it:
//! a non-finite input set between steps is refused naming the particle and quantity,
//! a non-finite result stops the run naming where it appeared. Not here: building,
//! energies, checkpoints.

use super::{World, WorldData};
use crate::engine::bond::blocks::LANES as BOND_LANES;
use crate::engine::contact::touching::BLOCK as SLOT_BLOCK;
use crate::engine::contact::{ParticleView, PlateContactStore, PlateView};
use crate::engine::integrate::{Damping, GatherList, Motion, PairResults};
use crate::engine::kernels::Kernels;
use crate::engine::plates::{Plate, gather_reactions};
use crate::engine::sanity::{
    self, Allow, CheckedAt, EnergyBaseline, EnergyNow, EnergyWatch, Sanity,
};
use crate::engine::state::Vec3;
use crate::error::{DembondError, Result};
use std::ops::Range;
use std::time::{Duration, Instant};

/// What a caller may do inside a step: a distributed world ([`crate::dist`]) replaces
/// the plate reactions this world's pairs sum by the sum over every rank's, now or
/// after the step. The unit type does nothing ([`World::step`]).
pub(crate) trait StepHook {
    /// Whether a step with this hook may run as a sweep on one thread ([`sweep`]):
    /// the hook then has nothing to do between the halves, and its
    /// [`StepHook::plate_reactions`] runs after every particle has moved.
    const SWEEPS: bool = false;
    /// Called once the plate pass has summed each plate's reaction from this world's
    /// pairs, before anything reads them (the servo, the plate work). Returns whether
    /// the reactions are final. If not (no plate's motion reads its reaction), the
    /// step moves the plates but leaves the plate work to the caller, handing it each
    /// plate's displacement in plate order ([`StepHook::plate_displaced`]): the caller
    /// subtracts `reaction · dx` from [`super::WorldData::plate_work_j`] plate by
    /// plate once it knows the reactions, which is this step's arithmetic.
    fn plate_reactions(&mut self, plates: &mut [Plate], pairs: &PlateContactStore) -> bool;
    /// A plate's displacement this step, when its reaction was not final.
    fn plate_displaced(&mut self, _dx_m: Vec3) {}
    /// Called between the two halves of the bond and sphere passes
    /// ([`PassHalves`]), or after the whole passes where the step has no halves: a
    /// split world receives its ghosts' state here, which only the second half reads.
    fn between_halves(&mut self, _data: &mut WorldData) -> Result<()> {
        Ok(())
    }
}

/// A step's bond and sphere passes in two halves: first the runs of bond blocks and
/// sphere pairs that name no ghost particle, then [`StepHook::between_halves`], then
/// the rest (a split world overlaps its ghost update with the first half,
/// [`crate::dist`]). Each block and pair is computed once, into its own slots, and the
/// gather reads them all after: the halves give the bits of the whole passes.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct PassHalves {
    /// Runs of bond blocks ([`crate::engine::bond::BondGraph::pass_blocks`]): those
    /// before the ghosts arrive, and those after.
    pub(crate) bond_blocks: [Vec<Range<usize>>; 2],
    /// Runs of sphere pairs (indices into the contact store's pairs), likewise.
    pub(crate) sphere_pairs: [Vec<Range<usize>>; 2],
    /// Runs of the particles the gather and the integration run over (a split
    /// world's owned particles: its ghosts' forces would be incomplete, and their
    /// state is overwritten by their owners' update).
    pub(crate) particles: Vec<Range<usize>>,
}

impl PassHalves {
    /// The runs as the step reads them.
    fn runs(&self) -> Runs<'_> {
        Runs {
            bond_blocks: [&self.bond_blocks[0], &self.bond_blocks[1]],
            sphere_pairs: [&self.sphere_pairs[0], &self.sphere_pairs[1]],
            particles: &self.particles,
        }
    }
}

/// [`PassHalves`] borrowed: what a step runs (one world's runs need no allocation).
struct Runs<'a> {
    bond_blocks: [&'a [Range<usize>]; 2],
    sphere_pairs: [&'a [Range<usize>]; 2],
    particles: &'a [Range<usize>],
}

impl StepHook for () {
    const SWEEPS: bool = true;
    #[inline]
    fn plate_reactions(&mut self, _: &mut [Plate], _: &PlateContactStore) -> bool {
        true
    }
}

/// What a step's passes, gather and integration hand to the rest of the step.
struct Passed {
    bonds: Duration,
    contacts: Duration,
    gather: Duration,
    integrate: Duration,
    /// The largest squared displacement from the Verlet references (NaN if any is).
    max_d2: f64,
    reactions_final: bool,
}

/// The bond and contact passes, the gather and the integration of a world on one
/// thread, in blocks of `block` particles: block by block, the pairs whose first
/// particle is in the block or below (those not yet computed), then the block's
/// gather and integration.
///
/// Why it is the staged step's bits: every pair's first particle is below its second
/// and the pairs come in order of their first particle (bonds: [`BondGraph::ordered`];
/// the contact stores keep theirs sorted). So when block `[lo, hi)` is gathered,
/// every pair of its particles has been computed (its first particle is below `hi`),
/// and no pair computed after it names one of its particles (such a pair's particles
/// are both at or above `hi`); a pair computed ahead of its block (the runs end on a
/// bond block of four or a contact block of 128) names particles that have not moved
/// yet. Each pair reads the state the staged passes read and writes its own slot, in
/// the same order (the runs follow one another through the pairs), and each
/// particle's sum is the gather's, in its lists' order. Bits unchanged, on one
/// thread or several.
///
/// Why it is faster: a block's pair results are still in the cache when its gather
/// reads them; staged, the gather reads them back from memory once the specimen's
/// arrays outgrow the caches (docs/performance.md, twenty-second part).
///
/// [`BondGraph::ordered`]: crate::engine::bond::BondGraph::ordered
#[allow(clippy::too_many_arguments)]
fn sweep(
    data: &mut WorldData,
    k: &Kernels,
    counted: Option<&[bool]>,
    block: usize,
    g: Vec3,
    damping: Damping,
    dt: f64,
) -> Passed {
    let n = data.model.len();
    let bonds_on = k.bonds.is_some() && !data.bonds.is_empty();
    let plates_on = k.contacts.is_some() && k.plates;
    let views: Vec<PlateView> = if plates_on {
        data.plates.iter().map(|p| p.view()).collect()
    } else {
        Vec::new()
    };
    // The pairs computed so far: bond blocks, sphere and plate candidates.
    let (mut bonds_done, mut spheres_done, mut plates_done) = (0, 0, 0);
    // Where a run of candidates (`pairs` sorted by first particle) must end to hold
    // every pair whose first particle is below `hi`: on a whole block of slots.
    let run_end = |pairs: &[[u32; 2]], hi: usize| {
        let below = pairs.partition_point(|p| (p[0] as usize) < hi);
        below.next_multiple_of(SLOT_BLOCK).min(pairs.len())
    };
    let mut p = Passed {
        bonds: Duration::ZERO,
        contacts: Duration::ZERO,
        gather: Duration::ZERO,
        integrate: Duration::ZERO,
        max_d2: 0.0,
        reactions_final: true,
    };
    let (mut gathered, mut gravity) = (0, 0);
    let mut lo = 0;
    while lo < n {
        let hi = (lo + block).min(n);
        let t0 = Instant::now();
        if let Some(bond_pass) = k.bonds
            && bonds_on
        {
            // At the last block, every bond: its block count.
            let end = data.bonds.first_below(hi as u32).div_ceil(BOND_LANES);
            if end > bonds_done {
                data.counters.bonds += bond_pass(
                    &mut data.bonds,
                    bonds_done..end,
                    &data.state.position,
                    &data.state.velocity,
                    &data.state.angular_velocity,
                    &data.model.radius,
                    dt,
                );
                bonds_done = end;
            }
        }
        let t1 = Instant::now();
        if let Some(ck) = &k.contacts {
            let pv = ParticleView::new(&data.model, &data.state, counted);
            let end = run_end(&data.contacts.pairs, hi);
            if end > spheres_done {
                let run = spheres_done..end;
                let (pairs, mut slots) = data.contacts.slots();
                let c = ck.sphere_pass(&pv, &pairs[run.clone()], slots.range(run), dt);
                data.counters.add_contacts(&c);
                spheres_done = end;
            }
            if plates_on {
                let end = run_end(&data.plate_contacts.pairs, hi);
                if end > plates_done {
                    let run = plates_done..end;
                    let (pairs, mut slots) = data.plate_contacts.slots();
                    let c = ck.plate_pass(&pv, &views, &pairs[run.clone()], slots.range(run), dt);
                    data.counters.add_plate_contacts(&c);
                    plates_done = end;
                }
            }
        }
        let t2 = Instant::now();
        let r = lo..hi;
        let (ni, gi) = gather_run(data, k, r.clone(), g);
        gathered += ni;
        gravity += gi;
        add_external_loads(data, r.clone());
        let t3 = Instant::now();
        move_run(data, k, r, damping, dt, &mut p.max_d2);
        let t4 = Instant::now();
        p.bonds += t1 - t0;
        p.contacts += t2 - t1;
        p.gather += t3 - t2;
        p.integrate += t4 - t3;
        lo = hi;
    }
    // Every pair computed, once.
    assert!(
        (!bonds_on || bonds_done == data.bonds.blocks())
            && (k.contacts.is_none() || spheres_done == data.contacts.pairs.len())
            && (!plates_on || plates_done == data.plate_contacts.pairs.len()),
        "a sweep left pairs out"
    );
    data.counters.gather += gathered;
    data.counters.gravity += gravity;
    if k.bonds.is_some() {
        data.bonds.collect_failed();
    }
    if plates_on {
        let t = Instant::now();
        let c = &data.plate_contacts;
        gather_reactions(&mut data.plates, &c.pairs, &c.touching);
        p.contacts += t.elapsed();
    }
    p
}

/// The gather ([`crate::engine::integrate::gather`]) of the particles `r`: their
/// bonds', touching contacts' and plates' results and gravity, in list order.
/// Returns the particles gathered and those given gravity.
fn gather_run(data: &mut WorldData, k: &Kernels, r: Range<usize>, g: Vec3) -> (u64, u64) {
    let mut lists: Vec<GatherList> = Vec::with_capacity(2);
    if k.bonds.is_some() && !data.bonds.is_empty() {
        lists.push(GatherList {
            csr: &data.bonds.csr,
            results: PairResults::Each(&data.bonds.out),
        });
    }
    if k.contacts.is_some() {
        let c = &data.contacts;
        lists.push(GatherList {
            csr: &c.csr,
            results: PairResults::Touching(&c.touching),
        });
    }
    let plate_list = k.plates.then(|| {
        let c = &data.plate_contacts;
        GatherList {
            csr: &c.csr,
            results: PairResults::Touching(&c.touching),
        }
    });
    (k.gather)(
        r.start,
        &mut data.state.force[r.clone()],
        &mut data.state.torque[r],
        &data.model.mass,
        g,
        &lists,
        plate_list,
    )
}

/// Adds the host's external forces and torques, if any, to the particles `r` (one
/// entry a particle: the step's input check refuses other lengths).
fn add_external_loads(data: &mut WorldData, r: Range<usize>) {
    if let Some(ext) = &data.external_force {
        for (f, e) in data.state.force[r.clone()].iter_mut().zip(&ext[r.clone()]) {
            *f += e;
        }
    }
    if let Some(ext) = &data.external_torque {
        for (t, e) in data.state.torque[r.clone()].iter_mut().zip(&ext[r]) {
            *t += e;
        }
    }
}

/// The integration of the particles `r`, raising `max_d2` to their largest squared
/// displacement from the Verlet references (NaN, if any, is kept: `max` would drop
/// it).
fn move_run(
    data: &mut WorldData,
    k: &Kernels,
    r: Range<usize>,
    damping: Damping,
    dt: f64,
    max_d2: &mut f64,
) {
    let st = &mut data.state;
    let (d2, done) = (k.integrate)(
        Motion {
            position: &mut st.position[r.clone()],
            velocity: &mut st.velocity[r.clone()],
            angular_velocity: &mut st.angular_velocity[r.clone()],
            orientation: &mut st.orientation[r.clone()],
        },
        &st.force[r.clone()],
        &st.torque[r.clone()],
        &data.model.inv_mass[r.clone()],
        &data.model.inv_inertia[r.clone()],
        &data.reference[r],
        damping,
        dt,
    );
    *max_d2 = if d2.is_nan() || max_d2.is_nan() {
        f64::NAN
    } else {
        max_d2.max(d2)
    };
    data.counters.add_integration(&done);
}

impl World {
    /// Advances the world by one time step.
    pub fn step(&mut self) -> Result<()> {
        self.step_with(&mut (), None)
    }

    /// [`World::step`] with a hook inside it, its bond and sphere passes in `halves`
    /// where given (after the pair lists' update: the halves must be those of the
    /// lists the passes run over).
    pub(crate) fn step_with<H: StepHook>(
        &mut self,
        hook: &mut H,
        halves: Option<&PassHalves>,
    ) -> Result<()> {
        // Only what was set from outside needs the check: the step's own results are
        // checked where they are made (the integration's finiteness test).
        if self.inputs_unchecked {
            self.check_inputs()?;
            super::sweep_from_env().map_err(|p| DembondError::Invalid(vec![p]))?;
            self.inputs_unchecked = false;
        }
        let watch_energy = !self.sanity.allows(Allow::EnergyGrowth);
        if watch_energy && self.watch.baseline.is_none() {
            self.take_energy_baseline();
        }
        if self.data.needs_rebuild {
            self.update_pairs()?;
        }
        let dt = self.data.dt;
        // One thread, one world and pairs in order: the sweep (same bits, [`sweep`]).
        let block = self.sweep_particles.filter(|_| {
            halves.is_none()
                && H::SWEEPS
                && rayon::current_num_threads() == 1
                && (self.kernels.bonds.is_none() || self.data.bonds.ordered())
        });
        self.swept = block.is_some();
        let counted = self.counted.as_deref();
        let data = &mut self.data;
        let k = &self.kernels;
        // One world: every block, pair and particle in one run, the second half empty.
        let all = [
            0..data.bonds.blocks(),
            0..data.contacts.pairs.len(),
            0..data.model.len(),
        ];
        let runs = match halves {
            Some(h) => h.runs(),
            None => Runs {
                bond_blocks: [std::slice::from_ref(&all[0]), &[]],
                sphere_pairs: [std::slice::from_ref(&all[1]), &[]],
                particles: std::slice::from_ref(&all[2]),
            },
        };
        let g = data.effects.gravity.map_or(Vec3::zeros(), Vec3::from);
        let damping = Damping {
            local: data.effects.local_damping.unwrap_or(0.0),
            viscous_per_s: data.effects.viscous_damping_per_s.unwrap_or(0.0),
        };
        let passed = if let Some(block) = block {
            let mut p = sweep(data, k, counted, block.get(), g, damping, dt);
            if k.contacts.is_some() && k.plates {
                p.reactions_final = hook.plate_reactions(&mut data.plates, &data.plate_contacts);
            }
            p
        } else {
            let mut bonds_s = Duration::ZERO;
            let mut contacts_s = Duration::ZERO;
            for half in 0..2 {
                if half == 1 {
                    hook.between_halves(data)?;
                }
                let t0 = Instant::now();
                if let Some(bond_pass) = k.bonds
                    && !data.bonds.is_empty()
                {
                    for run in runs.bond_blocks[half] {
                        data.counters.bonds += bond_pass(
                            &mut data.bonds,
                            run.clone(),
                            &data.state.position,
                            &data.state.velocity,
                            &data.state.angular_velocity,
                            &data.model.radius,
                            dt,
                        );
                    }
                }
                let t1 = Instant::now();
                if let Some(ck) = &k.contacts {
                    let pv = ParticleView::new(&data.model, &data.state, counted);
                    let (pairs, mut slots) = data.contacts.slots();
                    for run in runs.sphere_pairs[half] {
                        let n =
                            ck.sphere_pass(&pv, &pairs[run.clone()], slots.range(run.clone()), dt);
                        data.counters.add_contacts(&n);
                    }
                }
                bonds_s += t1 - t0;
                contacts_s += t1.elapsed();
            }
            if k.bonds.is_some() {
                data.bonds.collect_failed();
            }
            let t1 = Instant::now();
            let pv = ParticleView::new(&data.model, &data.state, counted);
            let mut reactions_final = true;
            if let Some(ck) = &k.contacts
                && k.plates
            {
                let views: Vec<PlateView> = data.plates.iter().map(|p| p.view()).collect();
                let (pairs, slots) = data.plate_contacts.slots();
                let n = ck.plate_pass(&pv, &views, pairs, slots, dt);
                data.counters.add_plate_contacts(&n);
                let c = &data.plate_contacts;
                gather_reactions(&mut data.plates, &c.pairs, &c.touching);
                reactions_final = hook.plate_reactions(&mut data.plates, c);
            }
            let t2 = Instant::now();
            let (mut n, mut gravity) = (0, 0);
            for r in runs.particles {
                let (ni, gi) = gather_run(data, k, r.clone(), g);
                n += ni;
                gravity += gi;
            }
            data.counters.gather += n;
            data.counters.gravity += gravity;
            add_external_loads(data, 0..data.model.len());
            let t_gathered = Instant::now();
            let mut max_d2: f64 = 0.0;
            for r in runs.particles {
                move_run(data, k, r.clone(), damping, dt, &mut max_d2);
            }
            Passed {
                bonds: bonds_s,
                contacts: contacts_s + (t2 - t1),
                gather: t_gathered - t2,
                integrate: t_gathered.elapsed(),
                max_d2,
                reactions_final,
            }
        };
        let Passed {
            bonds: bonds_s,
            contacts: contacts_s,
            gather: gather_s,
            integrate: integrate_s,
            max_d2,
            reactions_final,
        } = passed;
        let t_tail = Instant::now();
        if watch_energy {
            self.watch.work_in_j += self.work_of_fixed_and_loads(dt);
        }
        let mut plate_moved2: f64 = 0.0;
        let mut plate_step2: f64 = 0.0;
        for (p, r) in self.data.plates.iter_mut().zip(&self.data.plate_reference) {
            let before = p.center;
            p.advance(dt);
            let dx = p.center - before;
            if reactions_final {
                self.data.plate_work_j -= p.reaction.dot(&dx);
            } else {
                hook.plate_displaced(dx);
            }
            plate_moved2 = plate_moved2.max((p.center - r).norm_squared());
            plate_step2 = plate_step2.max((p.center - before).norm_squared());
        }
        let t3 = Instant::now();
        self.data.state.step += 1;
        self.data.state.time_s += dt;
        if self.kernels.bonds.is_some() {
            self.data.bonds.remove_failed(
                self.data.state.step,
                self.data.state.time_s,
                &self.data.state.position,
                &self.data.model.radius,
            );
        }
        let t4 = Instant::now();
        self.timers.bonds += bonds_s;
        self.timers.contacts += contacts_s;
        self.timers.gather += gather_s;
        self.timers.integrate += integrate_s + (t3 - t_tail);
        self.timers.failures += t4 - t3;
        if !max_d2.is_finite() {
            return Err(self.non_finite());
        }
        let half = 0.5 * self.data.skin_m;
        self.data.needs_rebuild = max_d2 > half * half || plate_moved2 > half * half;
        if self.data.needs_rebuild && !self.sanity.allows(Allow::FastParticles) {
            self.check_step_displacement(plate_step2)?;
        }
        if watch_energy
            && self
                .data
                .state
                .step
                .is_multiple_of(sanity::ENERGY_CHECK_EVERY_STEPS)
        {
            self.check_energy_growth()?;
        }
        Ok(())
    }

    /// What a step does before its passes: checks what was set from outside, and
    /// brings the pair list up to date if it is out of date. A second call before the
    /// step has nothing left to do (a split world calls it before its energy baseline).
    pub(crate) fn check_inputs_and_pairs(&mut self) -> Result<()> {
        // Only what was set from outside needs the check: the step's own results are
        // checked where they are made (the integration's finiteness test).
        if self.inputs_unchecked {
            self.check_inputs()?;
            self.inputs_unchecked = false;
        }
        if self.data.needs_rebuild {
            self.update_pairs()?;
        }
        Ok(())
    }

    /// The energy the growth check compares against, from now on.
    fn take_energy_baseline(&mut self) {
        let e = self.energies();
        self.watch = EnergyWatch {
            baseline: Some(EnergyBaseline {
                stored_j: e.kinetic_j() + e.bond_strain_j + e.contact_strain_j,
                gravity_potential_j: e.gravity_potential_j,
                plate_work_j: e.plate_work_j,
            }),
            work_in_j: 0.0,
        };
    }

    /// Work done in this step on the free particles by external loads, F·v dt, and by
    /// the particles with a prescribed motion through their contacts and bonds,
    /// −(F − m g)·v dt − T·ω dt (F holds what the others exert on them, and gravity).
    fn work_of_fixed_and_loads(&self, dt: f64) -> f64 {
        self.work_of_fixed_and_loads_where(dt, |_| true)
    }

    /// [`World::work_of_fixed_and_loads`] of the particles `counted` names (a split
    /// world's part counts those it owns).
    pub(crate) fn work_of_fixed_and_loads_where(
        &self,
        dt: f64,
        counted: impl Fn(usize) -> bool,
    ) -> f64 {
        let d = &self.data;
        let s = &d.state;
        let mut w = 0.0;
        if let Some(ext) = &d.external_force {
            for (k, f) in ext.iter().enumerate() {
                if d.model.inv_mass[k] != 0.0 && counted(k) {
                    w += f.dot(&s.velocity[k]) * dt;
                }
            }
        }
        if let Some(ext) = &d.external_torque {
            for (k, t) in ext.iter().enumerate() {
                if d.model.inv_mass[k] != 0.0 && counted(k) {
                    w += t.dot(&s.angular_velocity[k]) * dt;
                }
            }
        }
        if !self.fixed.is_empty() {
            let g = d.effects.gravity.map_or(Vec3::zeros(), Vec3::from);
            for &k in &self.fixed {
                let k = k as usize;
                if !counted(k) {
                    continue;
                }
                let mut f = s.force[k] - g * d.model.mass[k];
                if let Some(ext) = &d.external_force {
                    f -= ext[k];
                }
                let mut t = s.torque[k];
                if let Some(ext) = &d.external_torque {
                    t -= ext[k];
                }
                w -= f.dot(&s.velocity[k]) * dt;
                if d.effects.rotation {
                    w -= t.dot(&s.angular_velocity[k]) * dt;
                }
            }
        }
        w
    }

    /// Kinetic energy against all the energy available since the baseline.
    fn check_energy_growth(&self) -> Result<()> {
        let Some(b) = self.watch.baseline else {
            return Ok(());
        };
        let e = self.particle_energies();
        let now = EnergyNow {
            kinetic_j: e.kinetic_j(),
            gravity_potential_j: e.gravity_potential_j,
            plate_work_j: self.data.plate_work_j,
            work_in_j: self.watch.work_in_j,
        };
        sanity::check_energy_growth(
            &b,
            &now,
            self.sanity.energy_growth_factor,
            self.checked_at(),
        )
    }

    /// The step, time, time step and critical step, for a check's message.
    pub(crate) fn checked_at(&self) -> CheckedAt {
        let d = &self.data;
        CheckedAt {
            step: d.state.step,
            time_s: d.state.time_s,
            dt_s: d.dt,
            critical_s: d.critical.critical_s,
        }
    }

    /// A particle that moved more than half the skin and more than
    /// [`sanity::FAST_STEP_FRACTION_OF_RADIUS`] of its radius in this step, or a plate
    /// that moved more than half the skin.
    fn check_step_displacement(&self, plate_step2: f64) -> Result<()> {
        let d = &self.data;
        let half = 0.5 * d.skin_m;
        let dt = d.dt;
        // The largest ratio of this step's displacement to the particle's allowance.
        let mut worst = (1.0f64, None);
        for (k, (v, r)) in d.state.velocity.iter().zip(&d.model.radius).enumerate() {
            let allowed = half.max(sanity::FAST_STEP_FRACTION_OF_RADIUS * r);
            let ratio = v.norm() * dt / allowed;
            if ratio > worst.0 {
                worst = (ratio, Some(k));
            }
        }
        let what = if let Some(k) = worst.1 {
            let v = d.state.velocity[k].norm();
            format!(
                "particle {k} (radius {:e} m) moved {:e} m in one step (speed {v:e} m/s × dt {dt:e} s), more than half the skin ({half:e} m) and {} of its radius",
                d.model.radius[k],
                v * dt,
                sanity::FAST_STEP_FRACTION_OF_RADIUS
            )
        } else if plate_step2.sqrt() > half {
            format!(
                "a plate moved {:e} m in one step, more than half the skin ({half:e} m)",
                plate_step2.sqrt()
            )
        } else {
            return Ok(());
        };
        Err(DembondError::PhysicsCheck {
            check: Allow::FastParticles.name(),
            step: d.state.step,
            time_s: d.state.time_s,
            message: format!(
                "{what}: between two force evaluations it can pass through a plate or another sphere; use a smaller time step"
            ),
            switch: Sanity::switch(Allow::FastParticles),
        })
    }

    /// After a rebuild: the time step against the critical step, which contacts
    /// formed since the build may have lowered.
    pub(super) fn check_critical_step(&mut self) -> Result<()> {
        let (dt, c) = (self.data.dt, &self.data.critical);
        if dt <= c.critical_s || self.dt_unchecked {
            return Ok(());
        }
        let message = format!(
            "the time step {dt:e} s is above the critical step {:e} s of the contacts now present (limited by particle {}, {})",
            c.critical_s, c.particle, c.limit
        );
        if self.sanity.allows(Allow::AboveCritical) {
            // Warned once: the step stays above from here on.
            if !self.warned_above_critical {
                let w = format!("step {}: {message}", self.data.state.step);
                self.warnings.push(w);
                self.warned_above_critical = true;
            }
            return Ok(());
        }
        Err(DembondError::PhysicsCheck {
            check: Allow::AboveCritical.name(),
            step: self.data.state.step,
            time_s: self.data.state.time_s,
            message: format!("{message}; rerun with a lower safety factor"),
            switch: Sanity::switch(Allow::AboveCritical),
        })
    }

    /// Runs `n` steps.
    pub fn run(&mut self, n: u64) -> Result<()> {
        for _ in 0..n {
            self.step()?;
        }
        Ok(())
    }

    /// Refuses to step from a non-finite position, velocity or angular velocity (one
    /// set between steps: the state is public). Checked before the passes, so the
    /// error names the particle and quantity it was set on, at the step that would
    /// have run, rather than a neighbour it spread to through a bond or contact.
    /// One multiply-add per component: `c × 0` is NaN only for a non-finite `c`.
    fn check_inputs(&self) -> Result<()> {
        let n = self.data.model.len();
        for (name, loads) in [
            ("external forces", &self.data.external_force),
            ("external torques", &self.data.external_torque),
        ] {
            if let Some(l) = loads
                && l.len() != n
            {
                return Err(DembondError::Invalid(vec![crate::Problem::new(
                    name,
                    format!("{} entries", l.len()),
                    &format!("must have one per particle ({n})"),
                )]));
            }
        }
        let s = &self.data.state;
        let mut acc = 0.0f64;
        for ((x, v), w) in s.position.iter().zip(&s.velocity).zip(&s.angular_velocity) {
            acc += (x.x + x.y + x.z + v.x + v.y + v.z + w.x + w.y + w.z) * 0.0;
        }
        if acc == 0.0 {
            return Ok(());
        }
        for k in 0..s.len() {
            for (q, v) in [
                ("position", s.position[k]),
                ("velocity", s.velocity[k]),
                ("angular velocity", s.angular_velocity[k]),
            ] {
                if !v.iter().all(|c| c.is_finite()) {
                    return Err(DembondError::NonFinite {
                        quantity: q,
                        particle: k,
                        step: s.step + 1,
                        time_s: s.time_s,
                        value: format!("[{}, {}, {}]", v.x, v.y, v.z),
                    });
                }
            }
        }
        // Finite values whose sum overflowed: nothing to refuse.
        Ok(())
    }

    fn non_finite(&self) -> DembondError {
        let s = &self.data.state;
        for k in 0..s.len() {
            for (q, v) in [
                ("position", s.position[k]),
                ("velocity", s.velocity[k]),
                ("angular velocity", s.angular_velocity[k]),
                ("force", s.force[k]),
                ("torque", s.torque[k]),
            ] {
                if !v.iter().all(|c| c.is_finite()) {
                    return DembondError::NonFinite {
                        quantity: q,
                        particle: k,
                        step: s.step,
                        time_s: s.time_s,
                        value: format!("[{}, {}, {}]", v.x, v.y, v.z),
                    };
                }
            }
        }
        // Finite but so large that the displacement since the last pair-list rebuild
        // overflows when squared (|x| > 1e154 m): a blow-up all the same.
        for k in 0..s.len() {
            let d = s.position[k] - self.data.reference[k];
            if !d.norm_squared().is_finite() {
                return DembondError::NonFinite {
                    quantity: "squared displacement",
                    particle: k,
                    step: s.step,
                    time_s: s.time_s,
                    value: format!("[{:e}, {:e}, {:e}]", d.x, d.y, d.z),
                };
            }
        }
        DembondError::Other("non-finite state".into())
    }
}
