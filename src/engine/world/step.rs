//! One step of a [`World`] (the order is in [`super`]), and the checks around it:
//! a non-finite input set between steps is refused naming the particle and quantity,
//! a non-finite result stops the run naming where it appeared. Not here: building,
//! energies, checkpoints.

use super::World;
use crate::engine::contact::{PairForce, ParticleView, PlateView};
use crate::engine::csr::Csr;
use crate::engine::integrate::{Damping, Motion};
use crate::engine::plates::gather_reactions;
use crate::engine::state::Vec3;
use crate::error::{DembondError, Result};
use std::time::Instant;

impl World {
    /// Advances the world by one time step.
    pub fn step(&mut self) -> Result<()> {
        self.check_inputs()?;
        if self.data.needs_rebuild {
            self.rebuild_pairs();
        }
        let dt = self.data.dt;
        let t0 = Instant::now();
        let data = &mut self.data;
        let k = &self.kernels;
        if let Some(bond_pass) = k.bonds
            && !data.bonds.is_empty()
        {
            data.counters.bonds += bond_pass(
                &mut data.bonds,
                &data.state.position,
                &data.state.velocity,
                &data.state.angular_velocity,
                &data.model.radius,
                dt,
            );
        }
        let t1 = Instant::now();
        let pv = ParticleView {
            radius: &data.model.radius,
            mass: &data.model.mass,
            inertia: &data.model.inertia,
            material: &data.model.material,
            position: &data.state.position,
            velocity: &data.state.velocity,
            angular_velocity: &data.state.angular_velocity,
        };
        if let Some(ck) = &k.contacts {
            let c = &mut data.contacts;
            let n = ck.sphere_pass(&pv, &c.pairs, &mut c.history, &mut c.out, dt);
            data.counters.add_contacts(&n);
            if k.plates {
                let views: Vec<PlateView> = data.plates.iter().map(|p| p.view()).collect();
                let c = &mut data.plate_contacts;
                let n = ck.plate_pass(&pv, &views, &c.pairs, &mut c.history, &mut c.out, dt);
                data.counters.add_plate_contacts(&n);
                gather_reactions(&mut data.plates, &c.pairs, &c.out);
            }
        }
        let t2 = Instant::now();
        let g = data.effects.gravity.map_or(Vec3::zeros(), Vec3::from);
        let mut lists: Vec<(&Csr, &[PairForce])> = Vec::with_capacity(2);
        if k.bonds.is_some() && !data.bonds.is_empty() {
            lists.push((&data.bonds.csr, &data.bonds.out));
        }
        if k.contacts.is_some() {
            lists.push((&data.contacts.csr, &data.contacts.out));
        }
        let plate_list = k
            .plates
            .then(|| (&data.plate_contacts.csr, &data.plate_contacts.out[..]));
        let (n, gravity) = (k.gather)(
            &mut data.state.force,
            &mut data.state.torque,
            &data.model.mass,
            g,
            &lists,
            plate_list,
        );
        data.counters.gather += n;
        data.counters.gravity += gravity;
        if let Some(ext) = &data.external_force {
            for (f, e) in data.state.force.iter_mut().zip(ext) {
                *f += e;
            }
        }
        if let Some(ext) = &data.external_torque {
            for (t, e) in data.state.torque.iter_mut().zip(ext) {
                *t += e;
            }
        }
        let damping = Damping {
            local: data.effects.local_damping.unwrap_or(0.0),
            viscous_per_s: data.effects.viscous_damping_per_s.unwrap_or(0.0),
        };
        let (max_d2, done) = (k.integrate)(
            Motion {
                position: &mut data.state.position,
                velocity: &mut data.state.velocity,
                angular_velocity: &mut data.state.angular_velocity,
                orientation: &mut data.state.orientation,
            },
            &data.state.force,
            &data.state.torque,
            &data.model.inv_mass,
            &data.model.inv_inertia,
            &data.reference,
            damping,
            dt,
        );
        data.counters.add_integration(&done);
        let mut plate_moved2: f64 = 0.0;
        for (p, r) in self.data.plates.iter_mut().zip(&self.data.plate_reference) {
            let before = p.center;
            p.advance(dt);
            self.data.plate_work_j -= p.reaction.dot(&(p.center - before));
            plate_moved2 = plate_moved2.max((p.center - r).norm_squared());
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
        self.timers.bonds += t1 - t0;
        self.timers.contacts += t2 - t1;
        self.timers.integrate += t3 - t2;
        self.timers.failures += t4 - t3;
        if !max_d2.is_finite() {
            return Err(self.non_finite());
        }
        let half = 0.5 * self.data.skin_m;
        self.data.needs_rebuild = max_d2 > half * half || plate_moved2 > half * half;
        Ok(())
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
