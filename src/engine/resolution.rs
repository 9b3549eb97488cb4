//! The accuracy criterion beside the stability one: how long the shortest contact of
//! a world lasts at a given approach speed, and the step that resolves it in a given
//! number of steps. Not here: the stability limit ([`super::timestep`]), the count of
//! steps contacts actually lasted ([`super::contact::ContactDurations`]).
//!
//! The duration is the elastic one of the law's own normal spring, from its strain
//! energy U(δ) (each law's [`super::contact::SpringLaw::strain_energy`]): by energy
//! conservation ½ m* δ'² + U(δ) = ½ m* v², so
//!
//!   t_c = 2 ∫₀^δmax dδ / √(v² − 2 U(δ)/m*),   U(δmax) = ½ m* v²,
//!
//! integrated with δ = δmax (1 − s²), which removes the turning point's singularity,
//! by the midpoint rule on 2000 intervals. For Hertz it reproduces the closed form
//! t_c = 2.87 (m*² / (R* E*² v))^{1/5} to 1e-4 (tests/laws.rs). Damping shortens a
//! contact a little, so the elastic duration is the conservative one for a target.
//!
//! Pairs considered: for each pair of materials, the smallest sphere of each (the
//! lightest, so the shortest contact), and each plate with the smallest sphere of each
//! material (a plate is immovable: m* = m).

use super::world::World;

/// The shortest contact a world can have at one approach speed.
#[derive(Clone, Debug, PartialEq)]
pub struct ShortestContact {
    /// Its elastic duration (s).
    pub duration_s: f64,
    /// The approach speed it was computed for (m/s).
    pub approach_speed_m_s: f64,
    /// Which pair: `particle I and particle J` or `particle I and plate K`.
    pub pair: String,
}

/// Elastic contact duration (s) of a pair of effective mass `m_star` whose strain
/// energy is `energy(δ)`, at approach speed `v`; `None` if the spring never stops it
/// (no energy, or an overlap beyond `max_overlap` would be needed).
pub fn contact_duration(
    energy: impl Fn(f64) -> f64,
    m_star: f64,
    v: f64,
    max_overlap: f64,
) -> Option<f64> {
    let kinetic = 0.5 * m_star * v * v;
    if !(kinetic > 0.0 && kinetic.is_finite()) {
        return None;
    }
    // Bracket δmax by doubling, then bisect.
    let (mut lo, mut hi) = (0.0f64, max_overlap * 1e-9);
    while energy(hi) < kinetic {
        lo = hi;
        hi *= 2.0;
        if hi > max_overlap {
            return None;
        }
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if energy(mid) < kinetic {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-15 * hi {
            break;
        }
    }
    let d_max = 0.5 * (lo + hi);
    let n = 2000;
    let mut sum = 0.0;
    for k in 0..n {
        let s = (k as f64 + 0.5) / n as f64;
        let delta = d_max * (1.0 - s * s);
        let rate2 = v * v - 2.0 * energy(delta) / m_star;
        if rate2 > 0.0 {
            sum += 2.0 * d_max * s / rate2.sqrt();
        }
    }
    Some(2.0 * sum / n as f64)
}

impl World {
    /// The shortest elastic contact among the pairs this world's particles and plates
    /// can form, at approach speed `v` (m/s); `None` without a contact law or speed.
    pub fn shortest_contact(&self, v: f64) -> Option<ShortestContact> {
        let ck = self.kernels().contacts.as_deref()?;
        let m = self.model();
        // The smallest sphere of each material.
        let reps = m.smallest_free_per_material();
        let mut best: Option<ShortestContact> = None;
        let mut consider = |t: Option<f64>, pair: String| {
            if let Some(t) = t
                && best.as_ref().is_none_or(|b| t < b.duration_s)
            {
                best = Some(ShortestContact {
                    duration_s: t,
                    approach_speed_m_s: v,
                    pair,
                });
            }
        };
        for (a, &i) in reps.iter().enumerate() {
            for &j in &reps[a..] {
                let (ri, rj) = (m.radius[i], m.radius[j]);
                let m_star = m.mass[i] * m.mass[j] / (m.mass[i] + m.mass[j]);
                let (mi, mj) = (m.material[i], m.material[j]);
                let t = contact_duration(
                    |d| ck.sphere_energy(mi, mj, d, ri, rj),
                    m_star,
                    v,
                    ri.min(rj),
                );
                consider(t, format!("particles {i} and {j}"));
            }
            if self.effects().plates {
                for k in 0..self.plates().len() {
                    let r = m.radius[i];
                    let mat = m.material[i];
                    let t = contact_duration(|d| ck.plate_energy(mat, k, d, r), m.mass[i], v, r);
                    consider(t, format!("particle {i} and plate {k}"));
                }
            }
        }
        best
    }

    /// An estimate of the largest approach speed of the run (m/s): twice the fastest
    /// particle (two meeting head-on), plus the fastest plate, plus free fall over the
    /// height the particles and plates span along gravity, √(2 |g| H).
    pub fn estimated_approach_speed(&self) -> f64 {
        let s = self.state();
        let vmax = s.velocity.iter().map(|v| v.norm()).fold(0.0, f64::max);
        let plates = self
            .plates()
            .iter()
            .map(|p| p.view().velocity.norm())
            .fold(0.0, f64::max);
        let fall = match self.effects().gravity {
            Some(g) => {
                let g = nalgebra::Vector3::from(g);
                let gn = g.norm();
                if gn > 0.0 {
                    let dir = g / gn;
                    let along = s
                        .position
                        .iter()
                        .map(|x| x.dot(&dir))
                        .chain(self.plates().iter().map(|p| p.center.dot(&dir)));
                    let (lo, hi) = along.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), z| {
                        (a.min(z), b.max(z))
                    });
                    (2.0 * gn * (hi - lo).max(0.0)).sqrt()
                } else {
                    0.0
                }
            }
            None => 0.0,
        };
        2.0 * vmax + plates + fall
    }
}

impl World {
    /// Lowers the time step, if need be, so that the shortest contact at approach
    /// speed `approach_speed_m_s` (estimated by [`World::estimated_approach_speed`]
    /// when `None`) lasts at least `steps_per_contact` steps; the step stays the
    /// stability one when that is already finer. Returns the rule that set the step,
    /// as summaries report it (also [`World::time_step_rule`]).
    pub fn resolve_contacts(
        &mut self,
        steps_per_contact: f64,
        approach_speed_m_s: Option<f64>,
    ) -> crate::Result<String> {
        if !(steps_per_contact.is_finite() && steps_per_contact >= 1.0) {
            return Err(crate::DembondError::Invalid(vec![crate::Problem::new(
                "time_step.Auto.steps_per_contact",
                steps_per_contact,
                "must be a finite number ≥ 1",
            )]));
        }
        let stated = approach_speed_m_s.is_some();
        let v = approach_speed_m_s.unwrap_or_else(|| self.estimated_approach_speed());
        let how = if stated { "stated" } else { "estimated" };
        let rule = match self.shortest_contact(v) {
            Some(c) => {
                let dt_res = c.duration_s / steps_per_contact;
                let stability = self.dt();
                if dt_res < stability {
                    // Below the stability step, which is below the critical one.
                    self.set_dt_unchecked(dt_res);
                    format!(
                        "resolution: {steps_per_contact} steps over the shortest contact ({}, {:.4e} s at the {how} approach speed {v:.4e} m/s); the stability step would be {:.4e} s",
                        c.pair, c.duration_s, stability
                    )
                } else {
                    format!(
                        "stability (its step already gives {:.1} steps over the shortest contact, {}, {:.4e} s at the {how} approach speed {v:.4e} m/s)",
                        c.duration_s / self.dt(),
                        c.pair,
                        c.duration_s
                    )
                }
            }
            None => {
                format!("stability (no contact to resolve at the {how} approach speed {v:.4e} m/s)")
            }
        };
        self.set_time_step_rule(rule.clone());
        Ok(rule)
    }
}
