//! Gravity deposition: the packing settles under gravity in the engine itself.
//!
//! Spheres drawn from the distribution start on a loose cubic lattice (spacing 2.05
//! × the largest radius, jittered by the seeded RNG) filling the domain's footprint up
//! to the height needed; they fall under an accelerated gravity (1000 g: only the final
//! geometry matters, and it shortens the run a thousandfold) onto a steel floor, held
//! laterally by four steel plates (box) or by a ring of fixed spheres on the mantle
//! (cylinder: the engine's plates are flat, so the curved wall is a bumpy particle
//! wall, one sphere of the largest radius thick). Contacts are Hertz–Mindlin with low
//! friction (0.1) and restitution 0.2, with local damping 0.3, so the heap settles
//! dense. The run stops once the kinetic energy is below 1e-6 of the potential energy
//! the spheres lost (or after a step cap), then every sphere not wholly inside the
//! domain (within the overlap tolerance) is dropped, and a target density is met by
//! the same contact-preserving thinning as the constructive method.
//!
//! Settled spheres overlap their neighbours by the static Hertz overlap under the
//! accelerated gravity, about 1e-3 of the radius: inside MAXGAP, so the engine bonds
//! them.

use rand::RngExt;

use super::{Domain, Method, PackError, PackSpec, Packing};
use crate::engine::contact::{ContactModel, HertzMindlin};
use crate::engine::effects::Effects;
use crate::engine::model::Material;
use crate::engine::plates::{Plate, PlateMotion};
use crate::engine::state::Vec3;
use crate::engine::world::{ParticleSpec, TimeStep, WorldBuilder};

/// Accelerated gravity of the deposition (m/s²).
pub const DEPOSITION_GRAVITY_M_S2: f64 = 9810.0;

/// Packs by gravity deposition (see the module docs).
pub(crate) fn pack<R: rand::Rng + ?Sized>(
    spec: &PackSpec,
    rng: &mut R,
) -> Result<Packing, PackError> {
    let sampler = spec.distribution.sampler();
    let rmax = spec.distribution.max_radius_m();
    let vol = spec.domain.volume_m3();
    // Enough spheres to fill the domain at 64 % (more than any random packing reaches).
    let n = ((0.64 * vol / sampler.mean_volume_m3()).ceil() as usize).max(1);
    let s = 2.05 * rmax;
    let (lo, hi) = spec.domain.bounds();
    let inside_footprint = |x: f64, y: f64| match spec.domain {
        Domain::Cylinder { radius_m, .. } => (x * x + y * y).sqrt() <= radius_m - rmax,
        Domain::Box { size_m } => {
            x >= rmax && x <= size_m[0] - rmax && y >= rmax && y <= size_m[1] - rmax
        }
    };
    let mut sites = Vec::new();
    let mut z = rmax * 1.01;
    'fill: loop {
        let mut row = 0usize;
        let mut x = lo[0] + rmax;
        while x <= hi[0] - rmax + 1e-12 {
            let mut y = lo[1] + rmax;
            while y <= hi[1] - rmax + 1e-12 {
                if inside_footprint(x, y) {
                    sites.push([x, y, z]);
                    row += 1;
                    if sites.len() == n {
                        break 'fill;
                    }
                }
                y += s;
            }
            x += s;
        }
        if row == 0 {
            return Err(PackError::Invalid {
                field: "distribution (largest radius)".into(),
                value: format!("{rmax} m"),
                reason: "no lattice site fits the domain's footprint".into(),
            });
        }
        z += s;
    }
    let top = z + rmax;
    let mut b = WorldBuilder::new();
    let mut grain = Material::THESIS_CONCRETE;
    grain.young_modulus_pa = 17e9;
    let m = b.material(grain);
    let steel = b.material(Material::STEEL);
    let jitter = 0.02 * rmax;
    for site in &sites {
        let r = sampler.sample(rng);
        let c = Vec3::new(
            site[0] + jitter * (rng.random::<f64>() - 0.5),
            site[1] + jitter * (rng.random::<f64>() - 0.5),
            site[2],
        );
        b.particle(ParticleSpec::new(c, r, m));
    }
    let n_free = b.particles.len();
    let wall_h = top + s;
    let plate = |b: &mut WorldBuilder, name: &str, c: Vec3, h: Vec3| {
        let mut p = Plate::new(name, c, h, PlateMotion::Fixed, steel);
        p.contact.friction = 0.1;
        b.plate(p);
    };
    let t = rmax; // wall thickness (half)
    match spec.domain {
        Domain::Box { size_m } => {
            let (sx, sy) = (size_m[0], size_m[1]);
            let cz = 0.5 * wall_h;
            plate(
                &mut b,
                "floor",
                Vec3::new(0.5 * sx, 0.5 * sy, -t),
                Vec3::new(0.5 * sx + 2.0 * t, 0.5 * sy + 2.0 * t, t),
            );
            plate(
                &mut b,
                "x0",
                Vec3::new(-t, 0.5 * sy, cz),
                Vec3::new(t, 0.5 * sy + 2.0 * t, 0.5 * wall_h),
            );
            plate(
                &mut b,
                "x1",
                Vec3::new(sx + t, 0.5 * sy, cz),
                Vec3::new(t, 0.5 * sy + 2.0 * t, 0.5 * wall_h),
            );
            plate(
                &mut b,
                "y0",
                Vec3::new(0.5 * sx, -t, cz),
                Vec3::new(0.5 * sx + 2.0 * t, t, 0.5 * wall_h),
            );
            plate(
                &mut b,
                "y1",
                Vec3::new(0.5 * sx, sy + t, cz),
                Vec3::new(0.5 * sx + 2.0 * t, t, 0.5 * wall_h),
            );
        }
        Domain::Cylinder { radius_m, .. } => {
            let reach = radius_m + 2.0 * rmax;
            plate(
                &mut b,
                "floor",
                Vec3::new(0.0, 0.0, -t),
                Vec3::new(reach, reach, t),
            );
            // Fixed wall spheres of radius rmax, centres on radius R + rmax, touching
            // around the circle, rows 1.6 rmax apart and staggered.
            let ring = radius_m + rmax;
            let per_row = ((2.0 * std::f64::consts::PI * ring) / (2.0 * rmax)).ceil() as usize;
            let mut row = 0usize;
            let mut zw = rmax;
            while zw < wall_h {
                for k in 0..per_row {
                    let a = 2.0 * std::f64::consts::PI * (k as f64 + 0.5 * (row % 2) as f64)
                        / per_row as f64;
                    let mut p =
                        ParticleSpec::new(Vec3::new(ring * a.cos(), ring * a.sin(), zw), rmax, m);
                    p.fixed = true;
                    b.particle(p);
                }
                zw += 1.6 * rmax;
                row += 1;
            }
        }
    }
    b.law = ContactModel::HertzMindlin(HertzMindlin {
        restitution: 0.2,
        friction: 0.1,
        rolling_friction: 0.0,
        twisting_friction: 0.0,
    });
    b.effects = Effects {
        gravity: Some([0.0, 0.0, -DEPOSITION_GRAVITY_M_S2]),
        bonds: false,
        local_damping: Some(0.3),
        ..Effects::default()
    };
    b.time_step = TimeStep::Auto { safety: 0.5 };
    b.max_initial_overlap = 1.0; // wall spheres may touch each other
    let mut w = b.build().map_err(|e| PackError::Invalid {
        field: "gravity deposition".into(),
        value: String::new(),
        reason: e.to_string(),
    })?;
    let pe0: f64 = (0..n_free)
        .map(|k| w.model().mass[k] * DEPOSITION_GRAVITY_M_S2 * w.state().position[k].z)
        .sum();
    // Fall time from the top of the column, ×8 for the settling, as a cap.
    let fall = (2.0 * top / DEPOSITION_GRAVITY_M_S2).sqrt();
    let max_steps = ((8.0 * fall / w.dt()) as u64).max(2000);
    let mut steps = 0u64;
    while steps < max_steps {
        w.run(500).map_err(|e| PackError::Invalid {
            field: "gravity deposition".into(),
            value: format!("step {}", w.state().step),
            reason: e.to_string(),
        })?;
        steps += 500;
        let pe: f64 = (0..n_free)
            .map(|k| w.model().mass[k] * DEPOSITION_GRAVITY_M_S2 * w.state().position[k].z)
            .sum();
        let ke = w.energies().kinetic_j();
        if steps as f64 * w.dt() > fall && ke < 1e-6 * (pe0 - pe).max(f64::MIN_POSITIVE) {
            break;
        }
    }
    let tol = spec.overlap_tolerance.max(1e-2);
    let mut out = Packing::default();
    for k in 0..n_free {
        let x = w.state().position[k];
        let r = w.model().radius[k];
        if spec.domain.contains_sphere(&[x.x, x.y, x.z], r, tol * r) {
            out.centers.push([x.x, x.y, x.z]);
            out.radii.push(r);
        }
    }
    match spec.target_density {
        None => Ok(out),
        Some(t) => super::thin::thin_to_density(out, &spec.domain, t, spec.bond_gap_m, rng)
            .map_err(|e| match e {
                PackError::TargetUnreachable {
                    target, reached, ..
                } => PackError::TargetUnreachable {
                    method: Method::GravityDeposition,
                    target,
                    reached,
                },
                other => other,
            }),
    }
}
