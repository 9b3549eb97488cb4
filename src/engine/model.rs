//! The model: what is given and does not change during a run.
//!
//! Per-particle constants (radius, mass, rotational inertia, material) are kept as
//! struct-of-arrays, one `Vec` per quantity, indexed by the particle index
//! (`0..n_particles`). Materials are a small table referenced by index.
//!
//! Included: particle constants, materials and their pairwise effective properties.
//! Not included: anything that evolves (see [`crate::engine::state`]), bond and contact
//! parameters (see [`crate::engine::bond`] and [`crate::engine::contact`]).

use serde::{Deserialize, Serialize};

/// An isotropic elastic solid: the material of particles and plates.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// Mass density ρ (kg/m³). Concrete in the thesis (Table 11): 2400.
    pub density_kg_m3: f64,
    /// Young's modulus E (Pa). Concrete in the thesis (Table 11): 17 GPa.
    pub young_modulus_pa: f64,
    /// Poisson's ratio ν, in [0, 0.5). Concrete in the thesis (Table 11): 0.15.
    pub poisson_ratio: f64,
}

impl Material {
    /// The thesis's concrete particles (Table 11): ρ 2400 kg/m³, E 17 GPa, ν 0.15.
    pub const THESIS_CONCRETE: Material = Material {
        density_kg_m3: 2400.0,
        young_modulus_pa: 17.0e9,
        poisson_ratio: 0.15,
    };
    /// The thesis's steel plates (§5.3): ρ 7830 kg/m³, E 200 GPa, ν 0.3.
    pub const STEEL: Material = Material {
        density_kg_m3: 7830.0,
        young_modulus_pa: 200.0e9,
        poisson_ratio: 0.3,
    };

    /// Shear modulus G = E / (2 (1 + ν)) (Pa).
    pub fn shear_modulus_pa(&self) -> f64 {
        self.young_modulus_pa / (2.0 * (1.0 + self.poisson_ratio))
    }

    /// Bulk modulus K = E / (3 (1 − 2ν)) (Pa), used by the linear contact law.
    pub fn bulk_modulus_pa(&self) -> f64 {
        self.young_modulus_pa / (3.0 * (1.0 - 2.0 * self.poisson_ratio))
    }

    /// Checks the values make physical sense; `path` names the field in errors.
    pub fn validate(&self, path: &str, errors: &mut Vec<crate::Problem>) {
        crate::check_positive(errors, &format!("{path}.density_kg_m3"), self.density_kg_m3);
        crate::check_positive(
            errors,
            &format!("{path}.young_modulus_pa"),
            self.young_modulus_pa,
        );
        let nu = self.poisson_ratio;
        if !(nu.is_finite() && (0.0..0.5).contains(&nu)) {
            errors.push(crate::Problem::new(
                format!("{path}.poisson_ratio"),
                nu,
                "must be in [0, 0.5)",
            ));
        }
    }
}

/// Effective modulus of a pair, 1/E* = (1 − ν₁²)/E₁ + (1 − ν₂²)/E₂ (model.md §2).
pub fn effective_young_modulus(a: &Material, b: &Material) -> f64 {
    let inv = (1.0 - a.poisson_ratio.powi(2)) / a.young_modulus_pa
        + (1.0 - b.poisson_ratio.powi(2)) / b.young_modulus_pa;
    1.0 / inv
}

/// Effective shear modulus of a pair,
/// 1/G* = 2(2 − ν₁)(1 + ν₁)/E₁ + 2(2 − ν₂)(1 + ν₂)/E₂ (model.md §2; the thesis's
/// eq. 10 is a garbled form of this).
pub fn effective_shear_modulus(a: &Material, b: &Material) -> f64 {
    let term =
        |m: &Material| 2.0 * (2.0 - m.poisson_ratio) * (1.0 + m.poisson_ratio) / m.young_modulus_pa;
    1.0 / (term(a) + term(b))
}

/// Per-particle constants, struct-of-arrays (each `Vec` has length `n_particles`).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Model {
    /// Radius R (m).
    pub radius: Vec<f64>,
    /// Mass m = ρ 4/3 π R³ (kg).
    pub mass: Vec<f64>,
    /// 1/m (1/kg); 0 for a fixed particle, which then keeps its prescribed velocity
    /// and angular velocity whatever the forces.
    pub inv_mass: Vec<f64>,
    /// Rotational inertia of a solid sphere, 2/5 m R² (kg·m²).
    pub inertia: Vec<f64>,
    /// 1/I; 0 for a fixed particle.
    pub inv_inertia: Vec<f64>,
    /// Index into [`Model::materials`].
    pub material: Vec<u16>,
    /// The materials table: particle materials first, then plate materials.
    pub materials: Vec<Material>,
}

impl Model {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.radius.len()
    }

    /// Whether the model has no particle.
    pub fn is_empty(&self) -> bool {
        self.radius.is_empty()
    }

    /// The smallest free particle (1/m ≠ 0) of each material that has one, in
    /// material order: the one whose contacts are the fastest (contact stiffness grows
    /// more slowly with the radius than the mass).
    pub fn smallest_free_per_material(&self) -> Vec<usize> {
        let mut smallest: Vec<Option<usize>> = vec![None; self.materials.len()];
        for k in 0..self.len() {
            if self.inv_mass[k] == 0.0 {
                continue;
            }
            let slot = &mut smallest[self.material[k] as usize];
            if slot.is_none_or(|s| self.radius[k] < self.radius[s]) {
                *slot = Some(k);
            }
        }
        smallest.into_iter().flatten().collect()
    }

    /// Adds a material and returns its index.
    pub fn add_material(&mut self, m: Material) -> u16 {
        self.materials.push(m);
        (self.materials.len() - 1) as u16
    }

    /// Room for `additional` more particles in every per-particle array, exactly (as
    /// [`crate::engine::state::State::reserve_exact`]).
    pub fn reserve_exact(&mut self, additional: usize) {
        self.radius.reserve_exact(additional);
        self.mass.reserve_exact(additional);
        self.inertia.reserve_exact(additional);
        self.inv_mass.reserve_exact(additional);
        self.inv_inertia.reserve_exact(additional);
        self.material.reserve_exact(additional);
    }

    /// Appends a particle of the given radius and material; `fixed` particles get
    /// zero inverse mass and inertia.
    pub fn push_particle(&mut self, radius_m: f64, material: u16, fixed: bool) {
        let rho = self.materials[material as usize].density_kg_m3;
        let mass = rho * 4.0 / 3.0 * std::f64::consts::PI * radius_m.powi(3);
        let inertia = 0.4 * mass * radius_m * radius_m;
        self.radius.push(radius_m);
        self.mass.push(mass);
        self.inertia.push(inertia);
        self.inv_mass.push(if fixed { 0.0 } else { 1.0 / mass });
        self.inv_inertia
            .push(if fixed { 0.0 } else { 1.0 / inertia });
        self.material.push(material);
    }
}
