//! Uniaxial compression of a concrete cylinder between two rigid plates
//! (thesis chapters 5–6; model.md §5).
//!
//! The specimen (80 mm × 25 mm radius by default) is packed at the thesis's density
//! for the particle radius, bonded by MAXGAP and squeezed between two steel plates
//! 80 × 80 × 5 mm: the bottom plate is fixed, the top plate moves down at the loading
//! rate. Stress is the top plate's reaction over the initial cross-section, strain
//! the plate displacement over the initial height (eqs. 29–30); the lateral gauge of
//! [`crate::lab::measure`] gives the radial and volumetric strains and Poisson's ratio.
//!
//! The same driver runs the Brazilian (splitting) test ([`Loading::Brazilian`]): the
//! cylinder, packed the same way, is turned to lie on its side (its axis along y) and
//! squeezed across a diameter between the same flat plates; the stress of a record is
//! then the splitting tensile stress σt = 2P / (π D t) (ISRM 1978; ASTM D3967), the
//! strain the plates' approach over the diameter, and the gauge follows the horizontal
//! diameter through the centre ([`LateralGauge::across_disc`]).
//!
//! Stop rule: once past the peak, with bonds broken (at least 10 and 0.2 % of them, so
//! that the dips of the first stress waves do not count), the run stops when the
//! stress has fallen below `stop_below_peak` × peak (default 0.7) — well into
//! softening — or at `max_strain`.

use crate::dist::FramePiece;
use crate::engine::bond::{BondFailure, ParallelBond};
use crate::engine::contact::{ContactModel, HertzMindlin, PlateContact};
use crate::engine::effects::Effects;
use crate::engine::model::Material;
use crate::engine::plates::{Plate, PlateMotion};
use crate::engine::state::Vec3;
use crate::engine::world::{
    PairListUpdates, ParticleSpec, StageSeconds, TimeStep, World, WorldBuilder,
};
use crate::error::{DembondError, Result};
use crate::lab::cylinder_output::FramePieces;
use crate::lab::end_of_run::EndOfRun;
use crate::lab::measure::{LateralGauge, at_first_crossing, slope_through_origin};
use crate::lab::runner::{CheckpointFile, Reading, Runner};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// The thesis's packing density of the 80 × 25 mm cylinder against particle radius
/// (Table 16): radius (m), solid fraction.
pub const THESIS_DENSITY: [(f64, f64); 4] = [
    (0.5e-3, 0.537),
    (0.75e-3, 0.528),
    (1.0e-3, 0.520),
    (1.25e-3, 0.514),
];

/// The thesis's packing density for a radius, interpolated linearly in Table 16 and
/// held constant outside it.
pub fn thesis_density(radius_m: f64) -> f64 {
    let t = &THESIS_DENSITY;
    if radius_m <= t[0].0 {
        return t[0].1;
    }
    for k in 1..t.len() {
        if radius_m <= t[k].0 {
            let f = (radius_m - t[k - 1].0) / (t[k].0 - t[k - 1].0);
            return t[k - 1].1 + f * (t[k].1 - t[k - 1].1);
        }
    }
    t[t.len() - 1].1
}

/// Linear penalty springs for the plates, as stiff as one bond between two particles
/// of radius `r`: k_n = k̄n A = G_b / (2r) · π (λ r)², k_t = (k̄s/k̄n) k_n
/// ([`PlateSprings::BondEquivalent`]; the presets use Hertz with steel).
///
/// Why offer it: a concrete sphere (E = 17 GPa) pressed on steel by its share of a
/// 40 MPa load sinks δ = (F / (4/3 E* √R))^{2/3} ≈ 0.05 mm, which over two plate
/// faces is a strain of about 0.003 on a 30 mm specimen — as large as the material's
/// own strain at peak. LS-DYNA's node-to-surface penalty contact with a rigid plate is
/// stiff; the thesis's strain at peak (0.0028) is the bonded network's.
pub fn plate_penalty(bond: &ParallelBond, r: f64) -> crate::engine::contact::PlateStiffness {
    let rbar = bond.radius_rule.radius(r, r, bond.radius_multiplier);
    let kn = bond.modulus_pa / (2.0 * r) * std::f64::consts::PI * rbar * rbar;
    crate::engine::contact::PlateStiffness::Linear {
        normal_n_per_m: kn,
        tangential_n_per_m: bond.stiffness_ratio * kn,
    }
}

/// An isotropic compaction of the unbonded packing (PFC's "install isotropic stress"
/// step of material genesis, Potyondy & Cundall 2004 §3.1): the rearranged spheres,
/// without bonds and with the test's own contact law, are pressed at `pressure_pa` on
/// every face, by the triaxial test's membrane on the mantle and frictionless plates
/// servoed to the same stress at the ends, until both plates hold it within 2 % for
/// 200 steps with a kinetic energy below 1 % of the contacts' strain energy; the bonds
/// then form at MAXGAP in the compacted packing.
///
/// Why: the rearrangement ends when every overlap is below its tolerance, so the
/// pairs left touching are those its last moves left there, unevenly (bonds per
/// particle 3.68–4.23 from tenth to tenth of the default specimen's height,
/// docs/lab.md). A packing in equilibrium under a uniform stress carries it through
/// contacts spread as evenly as the stress.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Compaction {
    /// The isotropic stress (Pa), small beside the strength (PFC: about 0.1 % of
    /// it) so the contacts' overlaps stay far inside MAXGAP.
    pub pressure_pa: f64,
}

/// Which springs the plates use in a compression test.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum PlateSprings {
    /// Linear penalty springs as stiff as one bond ([`plate_penalty`]).
    BondEquivalent,
    /// `plate_contact.stiffness` as given (Hertz with steel in every preset).
    AsGiven,
}

/// Stronger bonds in a layer at each end of the specimen: a capped specimen, as a
/// laboratory caps a cylinder's ends so they are not its weakest planes.
///
/// Why: against a flat plate a particle has neighbours on one side only, so the end
/// layers of a packing have fewer bonds per particle than its core (measured on the
/// default specimen: 2.8 against 3.7–4.2 in the bottom and top tenths) and fail
/// first. Scaling σ̄c and τ̄c of the bonds there by `strength_factor` tests whether
/// the core then fails in the thesis's cones. Stiffness is left as it is.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EndCaps {
    /// Thickness of each cap from the plate's face (m): bonds whose midpoint lies
    /// this close to a face at the start are in a cap.
    pub thickness_m: f64,
    /// Factor on the tensile and shear strengths of the bonds in the caps.
    pub strength_factor: f64,
}

/// How the specimen is loaded.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Loading {
    /// Uniaxial compression along the cylinder's axis (z), the thesis's test.
    #[default]
    Uniaxial,
    /// The Brazilian test: the cylinder (the disc: radius D/2, height the thickness t)
    /// lies with its axis along y and is loaded across a diameter, along z, between
    /// flat platens; stress σt = 2P / (π D t).
    Brazilian,
    /// Triaxial compression: the cylinder in a flexible membrane at
    /// [`CylinderTest::confining_pa`] ([`crate::lab::membrane`]), first brought to
    /// that pressure all round (the top plate held at p A₀ by a servo), then loaded
    /// axially at the loading rate with the membrane kept at p; stress is the deviator
    /// q = F / A₀ − p, strain and the gauge count from the start of axial loading.
    Triaxial,
}

/// The Brazilian test's loading platens.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Jaws {
    /// Flat steel platens (ASTM D3967 without bearing strips).
    #[default]
    Flat,
    /// ISRM's curved jaws (1978): arcs of radius 1.5 × the disc's
    /// ([`crate::engine::contact::CurvedJaw`]), 1.2 R wide.
    Curved,
}

/// ISRM's jaw radius over the disc's radius.
pub const JAW_RADIUS_OVER_DISC: f64 = 1.5;
/// Half the jaws' width over the disc's radius: the arc spans ±23.6° of the jaw,
/// more than the ~10° ISRM expects in contact at failure.
pub const JAW_HALF_WIDTH_OVER_DISC: f64 = 0.6;

/// Everything that defines a compression test. SI units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CylinderTest {
    /// Preset name this test came from (for reports).
    pub preset: String,
    /// How the specimen is loaded: along its axis (the thesis's test) or across a
    /// diameter (the Brazilian test).
    pub loading: Loading,
    /// The Brazilian test's platens (flat for uniaxial compression).
    pub jaws: Jaws,
    /// Confining pressure p of the triaxial test (Pa).
    pub confining_pa: f64,
    /// Specimen radius (m). Thesis: 25 mm. For the Brazilian test, half the disc's
    /// diameter D.
    pub specimen_radius_m: f64,
    /// Specimen height (m). Thesis: 80 mm. For the Brazilian test, the disc's
    /// thickness t.
    pub specimen_height_m: f64,
    /// Particle radius (m), mono-disperse. Thesis: 0.5–1.25 mm, reference 0.75 mm.
    /// With [`CylinderTest::sizes`], the nominal radius: the skin, the bond-equivalent
    /// plate springs, the membrane's cells, the default density and the stop rule's
    /// distances are drawn from it.
    pub particle_radius_m: f64,
    /// Poly-disperse sizes (any [`crate::pack::SizeDistribution`], a sieve curve as
    /// `Grading`); `None`: every particle has `particle_radius_m`.
    pub sizes: Option<crate::pack::SizeDistribution>,
    /// Packing solid fraction; `None`: the thesis's value for the radius (Table 16).
    pub packing_density: Option<f64>,
    /// An isotropic compaction of the packing before the bonds form (`None`: the
    /// rearranged packing is bonded as it is, the thesis's protocol).
    #[serde(default)]
    pub compaction: Option<Compaction>,
    /// Packing seed.
    pub seed: u64,
    /// Top plate speed (m/s). Thesis: 0.03 mm/ms = 0.03 m/s.
    pub loading_rate_m_s: f64,
    /// Particle material (Table 11).
    pub particle: Material,
    /// Plate material (§5.3, steel).
    pub plate: Material,
    /// Particle–particle contact law (Table 12 friction and rolling friction).
    pub contact: ContactModel,
    /// Particle–plate friction and damping (FS 0.3, VDC 20 %).
    pub plate_contact: PlateContact,
    /// Particle–plate springs.
    pub plate_springs: PlateSprings,
    /// Stronger bonds at both ends (`None`: every bond as `bond` says, the thesis's).
    pub end_caps: Option<EndCaps>,
    /// Bonds added, least gap first, in the tenths of the height whose bond
    /// coordination falls short of the best-bonded tenth's, until each is within
    /// [`EQUALIZE_BELOW_BEST`] of it ([`equalize_coordination`]); `false`: the MAXGAP
    /// rule alone, the thesis's protocol.
    #[serde(default)]
    pub equalize_coordination: bool,
    /// Bond parameters (Table 13).
    pub bond: ParallelBond,
    /// Local damping α (Table 13: 0.2).
    pub local_damping: f64,
    /// Fraction of the critical time step.
    pub time_step_safety: f64,
    /// Density scaling: particle masses × this factor (1 = none); raises the critical
    /// step by √factor at the price of inertia effects.
    pub density_scale: f64,
    /// Verlet skin as a fraction of the particle radius.
    pub skin_over_radius: f64,
    /// Stop once past the peak when stress < this × peak.
    pub stop_below_peak: f64,
    /// Stop at this axial strain in any case.
    pub max_strain: f64,
    /// Axial strain between records.
    pub record_strain: f64,
    /// VTK frames to write over the run (0 = none).
    pub vtk_frames: usize,
    /// Write a checkpoint every this many steps (0 = not by steps). Only observers that
    /// keep files write checkpoints ([`Observer::checkpoint`]).
    pub checkpoint_every_steps: u64,
    /// Write a checkpoint every this many minutes of wall time (0 = not by time), at
    /// the first record step past it.
    pub checkpoint_every_minutes: f64,
    /// Physics sanity checks (all on by default; [`crate::engine::sanity`]).
    pub checks: crate::engine::sanity::Sanity,
    /// Which source lists the candidate pairs ([`crate::engine::pairs::PairSourceKind`]):
    /// rapier's broad phase by default. The same pairs with any, so the same results;
    /// `Grid` and `Bvh` hold no rapier bodies (less memory).
    #[serde(default)]
    pub pair_source: crate::engine::pairs::PairSourceKind,
}

impl Default for CylinderTest {
    fn default() -> Self {
        Self::preset("default").expect("default preset")
    }
}

/// Preset names.
pub const PRESETS: [&str; 4] = ["default", "thesis-parameters", "paper", "quick"];

impl CylinderTest {
    /// Particle and bond parameters for radius 1.25 mm that put the default test inside
    /// the ranges the thesis accepts for concrete (Table 15: strength 10–70 MPa, strain
    /// at peak 0.002–0.003, ν 0.1–0.2). From `dembond calibrate` towards Table 15's
    /// targets (docs/calibration.md, Report 1b, trial 20: G_b 904.8 GPa, particle E
    /// 48.1 GPa, σ̄c 647 MPa, τ̄c 324 MPa, k̄s/k̄n 0.517 gave 49.92 MPa, 0.00253, ν 0.131 by
    /// the surface fit the calibration aims at but 0.099 by the thesis's gauge), then
    /// k̄s/k̄n lowered by hand to 0.40 to raise the gauge's ν (ν rises as k̄s/k̄n falls):
    /// 53.36 MPa, strain at peak 0.00267, E 17.41 GPa, ν 0.119 (gauge) / 0.150 (surface),
    /// measured with `dembond cylinder` (docs/validation.md) at the step then (0.5 of
    /// the Gershgorin bound); at today's default step (0.7 of the operator's critical
    /// step, 2.5× larger) 51.86 MPa, 0.00262, 17.12 GPa, 0.118 / 0.149. The thesis's own Table 13
    /// parameters belong to its 0.75 mm sample; at 1.25 mm they give a softer specimen
    /// (37.78 MPa, strain at peak 0.0041, ν 0.080: `--preset thesis-parameters`).
    pub fn calibrated_at_1_25_mm(mut self) -> Self {
        self.particle.young_modulus_pa = 4.8069e10;
        self.bond.modulus_pa = 9.0483e11;
        self.bond.stiffness_ratio = 0.40;
        self.bond.tensile_strength_pa = 6.4725e8;
        self.bond.shear_strength_pa = 3.2362e8;
        self
    }

    /// The thesis's test with particles of radius `r` (m) at loading rate `v` (m/s).
    pub fn thesis(r: f64, v: f64) -> Self {
        CylinderTest {
            preset: "thesis".into(),
            loading: Loading::Uniaxial,
            jaws: Jaws::Flat,
            confining_pa: 0.0,
            specimen_radius_m: 25e-3,
            specimen_height_m: 80e-3,
            particle_radius_m: r,
            sizes: None,
            packing_density: None,
            compaction: None,
            seed: 1,
            loading_rate_m_s: v,
            particle: Material::THESIS_CONCRETE,
            plate: Material::STEEL,
            contact: ContactModel::HertzMindlin(HertzMindlin {
                restitution: 0.5,
                friction: 0.41,
                rolling_friction: 0.001,
                twisting_friction: 0.0,
            }),
            plate_contact: PlateContact {
                friction: 0.3,
                damping_ratio: 0.2,
                stiffness: crate::engine::contact::PlateStiffness::Law,
                ..PlateContact::default()
            },
            plate_springs: PlateSprings::AsGiven,
            end_caps: None,
            equalize_coordination: false,
            bond: ParallelBond::default(),
            local_damping: 0.2,
            time_step_safety: crate::engine::world::DEFAULT_SAFETY,
            density_scale: 1.0,
            skin_over_radius: 0.1,
            stop_below_peak: 0.7,
            max_strain: 0.01,
            record_strain: 1e-5,
            vtk_frames: 0,
            checkpoint_every_steps: 0,
            checkpoint_every_minutes: 10.0,
            checks: crate::engine::sanity::Sanity::default(),
            pair_source: Default::default(),
        }
    }

    /// A named preset: `paper` (radius 0.75 mm at 0.03 m/s, as the thesis),
    /// `default` (radius 1.25 mm at 0.3 m/s, minutes on 2 cores, with bond and particle
    /// parameters calibrated at that radius to the thesis's Table 15 targets:
    /// [`CylinderTest::calibrated_at_1_25_mm`]), `thesis-parameters` (the same specimen
    /// with the thesis's Table 11–13 parameters, which are those of its 0.75 mm
    /// sample), `quick` (a 40 × 12.5 mm cylinder of 1.25 mm particles at 1 m/s, for
    /// tests, with the thesis's parameters).
    pub fn preset(name: &str) -> Result<Self> {
        let mut t = match name {
            "paper" => Self::thesis(0.75e-3, 0.03),
            "default" => Self::thesis(1.25e-3, 0.3).calibrated_at_1_25_mm(),
            "thesis-parameters" => Self::thesis(1.25e-3, 0.3),
            "quick" => {
                let mut t = Self::thesis(1.25e-3, 1.0);
                t.specimen_radius_m = 12.5e-3;
                t.specimen_height_m = 40e-3;
                t.record_strain = 2e-5;
                t.max_strain = 0.02;
                t
            }
            other => {
                return Err(DembondError::Invalid(vec![crate::Problem::new(
                    "preset",
                    other,
                    &format!("unknown preset; one of {PRESETS:?}"),
                )]));
            }
        };
        t.preset = name.to_string();
        Ok(t)
    }
}

impl CylinderTest {
    /// The same test as a Brazilian test on a disc of diameter `diameter_m` and
    /// thickness `thickness_m`: everything else (particles, bonds, contacts, loading
    /// rate, outputs) is kept.
    pub fn brazilian(mut self, diameter_m: f64, thickness_m: f64) -> Self {
        self.loading = Loading::Brazilian;
        self.specimen_radius_m = 0.5 * diameter_m;
        self.specimen_height_m = thickness_m;
        self
    }

    /// The area the plate force is divided by (m²): the cross-section π R² for
    /// uniaxial compression; π D t / 2 for the Brazilian test, so that the stress is
    /// σt = 2P / (π D t).
    pub fn stress_area_m2(&self) -> f64 {
        let pi = std::f64::consts::PI;
        match self.loading {
            Loading::Uniaxial | Loading::Triaxial => pi * self.specimen_radius_m.powi(2),
            Loading::Brazilian => pi * self.specimen_radius_m * self.specimen_height_m,
        }
    }

    /// Checks every field; all problems are listed.
    pub fn validate(&self) -> Result<()> {
        let mut e = Vec::new();
        let pos =
            |e: &mut Vec<crate::Problem>, name: &str, v: f64| crate::check_positive(e, name, v);
        pos(&mut e, "specimen_radius_m", self.specimen_radius_m);
        pos(&mut e, "specimen_height_m", self.specimen_height_m);
        pos(&mut e, "particle_radius_m", self.particle_radius_m);
        pos(&mut e, "loading_rate_m_s", self.loading_rate_m_s);
        if let Some(c) = &self.compaction {
            pos(&mut e, "compaction.pressure_pa", c.pressure_pa);
        }
        pos(&mut e, "density_scale", self.density_scale);
        pos(&mut e, "skin_over_radius", self.skin_over_radius);
        pos(&mut e, "max_strain", self.max_strain);
        pos(&mut e, "record_strain", self.record_strain);
        crate::check_non_negative(
            &mut e,
            "checkpoint_every_minutes",
            self.checkpoint_every_minutes,
        );
        crate::check_range(&mut e, "time_step_safety", self.time_step_safety, 1e-6, 1.0);
        crate::check_range(&mut e, "stop_below_peak", self.stop_below_peak, 0.0, 1.0);
        crate::check_range(&mut e, "local_damping", self.local_damping, 0.0, 1.0);
        crate::check_non_negative(
            &mut e,
            "plate_contact.friction",
            self.plate_contact.friction,
        );
        crate::check_range(
            &mut e,
            "plate_contact.damping_ratio",
            self.plate_contact.damping_ratio,
            0.0,
            1.0,
        );
        if let Some(c) = &self.end_caps {
            pos(&mut e, "end_caps.thickness_m", c.thickness_m);
            pos(&mut e, "end_caps.strength_factor", c.strength_factor);
            if c.thickness_m.is_finite() && 2.0 * c.thickness_m >= self.specimen_height_m {
                e.push(crate::Problem::new(
                    "end_caps.thickness_m",
                    c.thickness_m,
                    "two caps would fill the specimen (need less than half its height)",
                ));
            }
        }
        crate::check_non_negative(&mut e, "confining_pa", self.confining_pa);
        if self.confining_pa != 0.0 && self.loading != Loading::Triaxial {
            e.push(crate::Problem::new(
                "confining_pa",
                self.confining_pa,
                "a confining pressure needs the triaxial test (`dembond triaxial`)",
            ));
        }
        if self.jaws == Jaws::Curved && self.loading != Loading::Brazilian {
            e.push(crate::Problem::new(
                "jaws",
                "Curved",
                "curved jaws load a disc across its diameter: only with the Brazilian test",
            ));
        }
        if let Some(d) = &self.sizes
            && let Err(crate::pack::PackError::Invalid {
                field,
                value,
                reason,
            }) = d.validate()
        {
            e.push(crate::Problem::new(
                format!("sizes.{field}"),
                value,
                &reason,
            ));
        }
        if let Some(d) = self.packing_density {
            crate::check_range(&mut e, "packing_density", d, 0.01, 0.74);
        }
        if self.particle_radius_m.is_finite()
            && self.particle_radius_m * 4.0 > self.specimen_radius_m.min(self.specimen_height_m)
        {
            e.push(crate::Problem::new(
                "particle_radius_m",
                self.particle_radius_m,
                "too large for the specimen (need at least 4 radii across)",
            ));
        }
        self.particle.validate("particle", &mut e);
        self.plate.validate("plate", &mut e);
        self.contact.validate("contact", &mut e);
        self.bond.validate("bond", &mut e);
        self.checks.validate("checks", &mut e);
        if self.bond.max_gap_m.is_finite()
            && self.particle_radius_m.is_finite()
            && self.bond.max_gap_m > self.particle_radius_m
        {
            e.push(crate::Problem::new(
                "bond.max_gap_m",
                self.bond.max_gap_m,
                &format!(
                    "larger than the particle radius ({} m): it would bond spheres that are not neighbours (the thesis's MAXGAP is 1e-5 m)",
                    self.particle_radius_m
                ),
            ));
        }
        // Limits on what can be estimated before packing: the particle count (a
        // 0.01 mm radius aborted the allocation) and the frames.
        let limits = crate::limits::current();
        if e.is_empty() {
            for r in [
                limits.check_particles(
                    "specimen_radius_m, specimen_height_m, particle_radius_m (particle count)",
                    pack_spec(self).estimated_particles(),
                ),
                limits.check_frames("vtk_frames", self.vtk_frames as f64),
            ] {
                if let Err(DembondError::Invalid(p)) = r {
                    e.extend(p);
                }
            }
        }
        if e.is_empty() {
            Ok(())
        } else {
            Err(DembondError::Invalid(e))
        }
    }
}

/// The packing a test's specimen is made by: its cylinder, mono-disperse spheres of
/// its radius by collective rearrangement at its density (the thesis's for the radius
/// by default), its seed and bond gap.
fn pack_spec(t: &CylinderTest) -> crate::pack::PackSpec {
    use crate::pack::{Domain, Method, PackSpec, SizeDistribution};
    let domain = Domain::Cylinder {
        radius_m: t.specimen_radius_m,
        height_m: t.specimen_height_m,
    };
    let sizes = t.sizes.clone().unwrap_or(SizeDistribution::Mono {
        radius_m: t.particle_radius_m,
    });
    let mut spec = PackSpec::new(domain, sizes, Method::Rearrange);
    spec.seed = t.seed;
    spec.target_density = Some(
        t.packing_density
            .unwrap_or_else(|| thesis_density(t.particle_radius_m)),
    );
    spec.bond_gap_m = t.bond.max_gap_m;
    spec
}

/// Packs the specimen of a test: mono-disperse spheres in the cylinder by collective
/// rearrangement at the test's density (the thesis's for the radius by default).
///
/// Why not the constructive method: it fills upwards from a flat base, so its top
/// face is rough by most of a radius (measured: particle tops from 29.2 to 30.0 mm on
/// a 30 mm specimen of 1 mm spheres); the top plate then meets one particle first and
/// the whole load goes through it. Rearrangement presses spheres against every wall,
/// so both ends are flat (tops within 0.012 mm of the plate), like a ground specimen.
pub fn make_specimen(t: &CylinderTest) -> Result<Specimen> {
    let t0 = Instant::now();
    let spec = pack_spec(t);
    let mut p =
        crate::pack::pack(&spec).map_err(|e| DembondError::Other(format!("packing: {e}")))?;
    let mut density = p.solid_volume_m3() / spec.domain.volume_m3();
    if let Some(c) = &t.compaction {
        let (centers, volume) = compact(t, &p.centers, &p.radii, c)?;
        p.centers = centers;
        density = p.solid_volume_m3() / volume;
    }
    // Centre the specimen on x = y = 0 with its base at z = 0 (the packer's frame); a
    // Brazilian disc is turned onto its side, its axis along y through z = R, so the
    // plates load it across a diameter.
    let centers = match t.loading {
        Loading::Uniaxial | Loading::Triaxial => p.centers,
        Loading::Brazilian => {
            let (h, r) = (t.specimen_height_m, t.specimen_radius_m);
            p.centers
                .iter()
                .map(|c| [c[0], c[2] - 0.5 * h, c[1] + r])
                .collect()
        }
    };
    Ok(Specimen {
        centers,
        radii: p.radii,
        density,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

/// One record of the stress–strain series.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// Simulated time (s).
    pub time_s: f64,
    /// Axial strain ε = δ / L₀ (compression positive).
    pub axial_strain: f64,
    /// Stress σ = F_top / A₀ (Pa, compression positive).
    pub stress_pa: f64,
    /// Stress from the bottom plate's reaction (Pa).
    pub stress_bottom_pa: f64,
    /// Radial strain of the thesis's gauge (expansion positive).
    pub radial_strain: f64,
    /// Axial strain of the gauge's top and bottom particles.
    pub gauge_axial_strain: f64,
    /// Radial strain of the surface fit.
    pub radial_strain_surface: f64,
    /// Volumetric strain ε_h − 2 ε_r (compaction positive).
    pub volumetric_strain: f64,
    /// Bonds broken in tension so far.
    pub broken_tension: usize,
    /// Bonds broken in shear so far.
    pub broken_shear: usize,
    /// Kinetic energy (J).
    pub kinetic_energy_j: f64,
    /// Work done by the plates on the specimen (J).
    pub plate_work_j: f64,
}

/// What a compression test found.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Summary {
    /// Preset and parameters.
    pub test: Option<CylinderTest>,
    /// Particles.
    pub particles: usize,
    /// Bonds formed.
    pub bonds: usize,
    /// Packing solid fraction reached.
    pub packing_density: f64,
    /// Mean bonds per particle.
    pub mean_bond_coordination: f64,
    /// Peak stress (Pa).
    pub peak_stress_pa: f64,
    /// Axial strain at the peak.
    pub strain_at_peak: f64,
    /// Secant Young's modulus at 40 % of the peak (Pa).
    pub young_modulus_pa: f64,
    /// Poisson's ratio by the thesis's gauge (eqs. 31–34) at 40 % of the peak.
    pub poisson_ratio: f64,
    /// Poisson's ratio of the surface fit, slope of ε_r against ε_h up to 40 % of peak.
    pub poisson_ratio_surface: f64,
    /// Bonds broken in tension.
    pub broken_bonds_tension: usize,
    /// Bonds broken in shear.
    pub broken_bonds_shear: usize,
    /// Largest kinetic energy before the peak (J).
    pub max_kinetic_energy_before_peak_j: f64,
    /// Kinetic energy over plate work at the peak: ≪ 1 means quasi-static.
    pub kinetic_over_work_at_peak: f64,
    /// (σ_top − σ_bottom) / σ_top at the instant of the peak. Not a quasi-static
    /// measure on its own: the plate nearer the layer that starts to fail feels the
    /// drop first, a wave transit time (L/c ≈ 30 µs on the 80 mm specimen) before the
    /// other, so this is large when failure starts at the bottom and small when it
    /// starts at the top (measured: 15.8 % and 0.6 % for the default specimen and
    /// the same specimen upside down). Use [`Summary::plate_force_imbalance_rms`] and
    /// [`Summary::bottom_plate_peak_stress_pa`].
    pub plate_force_imbalance_at_peak: f64,
    /// Root mean square of (σ_top − σ_bottom) / σ_top over the loading branch, the
    /// records before the peak between 20 % and 90 % of the peak stress: the stress
    /// waves' share of the load, 0 in equilibrium. The quasi-static check on forces
    /// (a small kinetic energy does not imply it is small).
    pub plate_force_imbalance_rms: f64,
    /// The bottom (fixed) plate's largest stress up to the top plate's peak (Pa): the
    /// strength as the other plate measures it.
    pub bottom_plate_peak_stress_pa: f64,
    /// Time step (s).
    pub dt_s: f64,
    /// Lowest critical time step seen during the run (s).
    pub critical_dt_s: f64,
    /// Its guaranteed lower bound (block Gershgorin) (s).
    #[serde(default)]
    pub critical_gershgorin_dt_s: f64,
    /// What limits the critical step.
    #[serde(default)]
    pub critical_limit: String,
    /// Whether the time step ended above that critical step (new contacts stiffened
    /// the model): results are then suspect; rerun with a lower safety factor.
    pub time_step_above_critical: bool,
    /// Warnings of the sanity checks allowed to pass (`--allow`), in order, then an
    /// under-resolved contact warning.
    #[serde(default)]
    pub warnings: Vec<String>,
    /// How many steps the contacts that ended lasted (fewest, median).
    #[serde(default)]
    pub contact_steps: crate::engine::contact::ContactStepsReport,
    /// Steps run.
    pub steps: u64,
    /// Wall time of the packing (s).
    pub packing_wall_s: f64,
    /// Wall time of the loading (s).
    pub wall_s: f64,
    /// Particle-steps per second of the loading.
    pub particle_steps_per_s: f64,
    /// Worker threads of the pool the run ended in (a resumed run may have used
    /// others before; the results do not depend on it).
    pub threads: usize,
    /// Why the run stopped.
    pub stop_reason: String,
    /// Specimen height at the start of loading, L₀ (m).
    pub initial_height_m: f64,
    /// Wall time per stage of the loading (s): pair rebuilds, bonds, contacts,
    /// gather + integration, bond removal.
    pub stage_wall_s: StageSeconds,
    /// Each rank's load when the world was split over ranks (`mpirun`): particles,
    /// ghosts, pairs, bonds, slab, stage times (rank 0's are `stage_wall_s`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub ranks: Vec<crate::dist::RankLoad>,
    /// How the pair list was brought up to date in this session of the loading (full
    /// rebuilds, partial refreshes; a resumed run counts from its resume).
    #[serde(default)]
    pub pair_list_updates: PairListUpdates,
    /// Broken bonds in ten equal slices of the initial height, bottom to top, by
    /// the height of the failure point ([`crack_distribution`]).
    pub broken_bonds_by_height: [usize; 10],
    /// Share of the broken bonds that failed within two particle diameters of a
    /// plate's initial face: near 1, the damage is confined to the end layers; the
    /// share of the specimen's height that band covers is its value for damage spread
    /// evenly.
    pub broken_bonds_near_plates_fraction: f64,
    /// The plate force at the peak (N): the peak stress (plus the confining pressure
    /// of a triaxial test) times the stress area (P of the Brazilian test).
    pub peak_load_n: f64,
    /// Triaxial test: the confining pressure σ3 = p (Pa); the peak stress is then the
    /// deviator q, and σ1 = q + p. 0 for the other tests.
    pub confining_pa: f64,
    /// Triaxial test: steps of the confining stage before axial loading.
    pub consolidation_steps: u64,
    /// Brazilian test: the share of broken bonds within D/6 of the loaded diameter
    /// ([`central_band_fraction`]; about 0.42 for damage spread evenly); NaN for
    /// uniaxial compression.
    pub broken_bonds_central_band_fraction: f64,
    /// Bonds per particle at the start of loading, in the same ten slices of the
    /// height (by the initial positions; every bond formed, broken or not, counted
    /// at both its particles' slices): how much weaker the layers at the plates are.
    pub bond_coordination_by_height: [f64; 10],
}

impl Record {
    /// (σ_top − σ_bottom) / σ_top: the share of the driven plate's force the fixed one
    /// did not feel at this instant (NaN while the top plate carries nothing).
    pub fn plate_force_imbalance(&self) -> f64 {
        if self.stress_pa > 0.0 {
            (self.stress_pa - self.stress_bottom_pa) / self.stress_pa
        } else {
            f64::NAN
        }
    }
}

/// One triaxial test's peak: σ3 = p, the deviator q and σ1 = q + p at the peak.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TriaxialPoint {
    /// Confining pressure σ3 (Pa).
    pub sigma3_pa: f64,
    /// Peak deviator q (Pa).
    pub deviator_peak_pa: f64,
    /// σ1 = q + σ3 at the peak (Pa).
    pub sigma1_pa: f64,
    /// Axial strain at the peak.
    pub strain_at_peak: f64,
}

impl TriaxialPoint {
    /// The point of a triaxial test's summary.
    pub fn of(s: &Summary) -> Self {
        TriaxialPoint {
            sigma3_pa: s.confining_pa,
            deviator_peak_pa: s.peak_stress_pa,
            sigma1_pa: s.peak_stress_pa + s.confining_pa,
            strain_at_peak: s.strain_at_peak,
        }
    }
}

/// The failure envelope fitted to triaxial peaks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Envelope {
    /// The peaks.
    pub points: Vec<TriaxialPoint>,
    /// Richart's σ1 = fc + k σ3: fc (Pa), by least squares.
    pub richart_fc_pa: f64,
    /// Richart's k (about 4 for normal concrete, Richart, Brandtzaeg & Brown 1928).
    pub richart_k: f64,
    /// Mohr–Coulomb friction angle φ (degrees) from k = (1 + sin φ) / (1 − sin φ).
    pub friction_angle_deg: f64,
    /// Mohr–Coulomb cohesion c (Pa) from fc = 2c cos φ / (1 − sin φ).
    pub cohesion_pa: f64,
    /// Root mean square of the fit's residuals in σ1 (Pa).
    pub rms_residual_pa: f64,
}

/// Fits σ1 = fc + k σ3 by least squares to two or more peaks and turns it into
/// Mohr–Coulomb's c and φ (the principal-stress form of τ = c + σ tan φ). With fewer
/// than two distinct pressures, or k ≤ 1, the fit's numbers are NaN.
pub fn fit_envelope(points: &[TriaxialPoint]) -> Envelope {
    let n = points.len() as f64;
    let mx = points.iter().map(|p| p.sigma3_pa).sum::<f64>() / n;
    let my = points.iter().map(|p| p.sigma1_pa).sum::<f64>() / n;
    let sxx: f64 = points.iter().map(|p| (p.sigma3_pa - mx).powi(2)).sum();
    let sxy: f64 = points
        .iter()
        .map(|p| (p.sigma3_pa - mx) * (p.sigma1_pa - my))
        .sum();
    let (k, fc) = if points.len() >= 2 && sxx > 0.0 {
        let k = sxy / sxx;
        (k, my - k * mx)
    } else {
        (f64::NAN, f64::NAN)
    };
    let rms = (points
        .iter()
        .map(|p| (p.sigma1_pa - fc - k * p.sigma3_pa).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    let (phi, c) = if k > 1.0 {
        let sin = (k - 1.0) / (k + 1.0);
        let phi = sin.asin();
        (phi.to_degrees(), fc * (1.0 - sin) / (2.0 * phi.cos()))
    } else {
        (f64::NAN, f64::NAN)
    };
    Envelope {
        points: points.to_vec(),
        richart_fc_pa: fc,
        richart_k: k,
        friction_angle_deg: phi,
        cohesion_pa: c,
        rms_residual_pa: rms,
    }
}

/// Share of the broken bonds whose failure point lies within D/6 of the loaded
/// diameter (|x| < R/3 on a disc of radius `radius_m` lying with its axis along y):
/// the central third of the disc's width. A splitting crack puts most of them there;
/// damage spread evenly over the face would put about 42 % there (the central band's
/// share of the disc's area: (2/π)(θ + sin θ cos θ) with sin θ = 1/3). NaN when no
/// bond broke.
pub fn central_band_fraction(broken: &[BondFailure], radius_m: f64) -> f64 {
    if broken.is_empty() {
        return f64::NAN;
    }
    let central = broken
        .iter()
        .filter(|f| f.position[0].abs() < radius_m / 3.0)
        .count();
    central as f64 / broken.len() as f64
}

/// Which tenth of the height `l0_m` above `z0_m` holds `z_m` (0 = bottom; points
/// outside fall in the end tenths).
pub(crate) fn tenth_of_height(z_m: f64, z0_m: f64, l0_m: f64) -> usize {
    (((z_m - z0_m) / l0_m * 10.0).floor().max(0.0) as usize).min(9)
}

/// Particles and bond ends in each tenth, for particles in the tenths `slice` and the
/// bonds `pairs`.
fn bond_ends_by_tenth<'a>(
    slice: &[usize],
    pairs: impl Iterator<Item = &'a [u32; 2]>,
) -> ([usize; 10], [usize; 10]) {
    let mut particles = [0usize; 10];
    for &s in slice {
        particles[s] += 1;
    }
    let mut ends = [0usize; 10];
    for &[a, b] in pairs {
        ends[slice[a as usize]] += 1;
        ends[slice[b as usize]] += 1;
    }
    (particles, ends)
}

/// Where the bonds broke along the axis: counts in ten equal slices of the initial
/// height `l0_m` above the bottom plate's face `z0_m` (points outside fall in the end
/// slices), and the share within 4 radii (two diameters) of either initial face.
pub fn crack_distribution(
    broken: &[crate::engine::bond::BondFailure],
    z0_m: f64,
    l0_m: f64,
    particle_radius_m: f64,
) -> ([usize; 10], f64) {
    let mut hist = [0usize; 10];
    let mut near = 0usize;
    for f in broken {
        hist[tenth_of_height(f.position[2], z0_m, l0_m)] += 1;
        let band = 4.0 * particle_radius_m;
        let z = f.position[2] - z0_m;
        if z < band || z > l0_m - band {
            near += 1;
        }
    }
    let share = if broken.is_empty() {
        f64::NAN
    } else {
        near as f64 / broken.len() as f64
    };
    (hist, share)
}

/// Root mean square of (σ_top − σ_bottom) / σ_top over the records of `pre` (the
/// loading branch) whose top stress lies between 20 % and 90 % of `peak_pa`; NaN
/// when none does.
pub fn plate_force_imbalance_rms(pre: &[Record], peak_pa: f64) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for r in pre {
        if r.stress_pa > 0.2 * peak_pa && r.stress_pa < 0.9 * peak_pa {
            let d = r.plate_force_imbalance();
            sum += d * d;
            n += 1;
        }
    }
    if n == 0 {
        f64::NAN
    } else {
        (sum / n as f64).sqrt()
    }
}

/// One result over several specimens: the values, their mean and sample standard
/// deviation (NaN below two values).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct MeanSd {
    /// The values, one per specimen.
    pub values: Vec<f64>,
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation, √(Σ (x − mean)² / (n − 1)).
    pub sd: f64,
}

impl MeanSd {
    /// Mean and sample standard deviation of `values`.
    pub fn of(values: Vec<f64>) -> Self {
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let sd = if values.len() < 2 {
            f64::NAN
        } else {
            (values.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        };
        MeanSd { values, mean, sd }
    }
}

/// A test's results over several specimens (packing seeds): a bonded packing past its
/// linear range is chaotic, so one specimen is one sample (measured on the default
/// preset: ±13 % in strength between seeds; docs/validation.md).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SeedStatistics {
    /// The seeds, in the order of the values.
    pub seeds: Vec<u64>,
    /// Peak stress (Pa).
    pub peak_stress_pa: MeanSd,
    /// Strain at the peak.
    pub strain_at_peak: MeanSd,
    /// Secant Young's modulus at 40 % of the peak (Pa).
    pub young_modulus_pa: MeanSd,
    /// Poisson's ratio, the thesis's gauge.
    pub poisson_ratio: MeanSd,
    /// Poisson's ratio, the surface fit.
    pub poisson_ratio_surface: MeanSd,
}

impl SeedStatistics {
    /// The statistics of the runs `(seed, summary)`.
    pub fn of(runs: &[(u64, &Summary)]) -> Self {
        let col = |f: fn(&Summary) -> f64| MeanSd::of(runs.iter().map(|(_, s)| f(s)).collect());
        SeedStatistics {
            seeds: runs.iter().map(|(k, _)| *k).collect(),
            peak_stress_pa: col(|s| s.peak_stress_pa),
            strain_at_peak: col(|s| s.strain_at_peak),
            young_modulus_pa: col(|s| s.young_modulus_pa),
            poisson_ratio: col(|s| s.poisson_ratio),
            poisson_ratio_surface: col(|s| s.poisson_ratio_surface),
        }
    }
}

/// A specimen: sphere centres and radii (m), and the solid fraction.
#[derive(Clone, Debug, Default)]
pub struct Specimen {
    /// Centres (m).
    pub centers: Vec<[f64; 3]>,
    /// Radii (m).
    pub radii: Vec<f64>,
    /// Solid fraction of the cylinder.
    pub density: f64,
    /// Wall time to make it (s).
    pub wall_s: f64,
}

impl Specimen {
    /// Lowest sphere bottom and highest sphere top (m): where the plates' faces go.
    pub fn z_range(&self) -> (f64, f64) {
        let mut zmin = f64::INFINITY;
        let mut zmax = f64::NEG_INFINITY;
        for (c, &r) in self.centers.iter().zip(&self.radii) {
            zmin = zmin.min(c[2] - r);
            zmax = zmax.max(c[2] + r);
        }
        (zmin, zmax)
    }
}

/// The bottom plate's face (m): the base of the specimen, z of the initial height's
/// origin. The bottom plate is fixed, so this holds for the whole run.
pub fn bottom_face_z(w: &World) -> f64 {
    faces_z(w.plates()).0
}

/// The top plate's face (m), a jaw's apex.
pub fn top_face_z(w: &World) -> f64 {
    faces_z(w.plates()).1
}

/// How far a plate's face towards the specimen lies inside its box (m): a jaw's
/// sagitta, 0 for a flat plate.
fn jaw_depth(p: &Plate) -> f64 {
    p.jaw.map_or(0.0, |j| j.sagitta_m(p.half_extents.x))
}

/// ISRM's jaw for a disc of radius `r_disc_m` ([`JAW_RADIUS_OVER_DISC`]) on the face
/// `face`, and its plate's half width ([`JAW_HALF_WIDTH_OVER_DISC`]).
fn isrm_jaw(r_disc_m: f64, face: i8) -> (crate::engine::contact::CurvedJaw, f64) {
    let jaw = crate::engine::contact::CurvedJaw {
        radius_m: JAW_RADIUS_OVER_DISC * r_disc_m,
        face,
    };
    (jaw, JAW_HALF_WIDTH_OVER_DISC * r_disc_m)
}

/// The depth of ISRM's jaw's arc for a disc of radius `r_disc_m` (m).
pub fn jaw_sagitta(r_disc_m: f64) -> f64 {
    let (jaw, half_width) = isrm_jaw(r_disc_m, 1);
    jaw.sagitta_m(half_width)
}

/// Builds the world of a test from a specimen: plates touching the highest and
/// lowest particles.
pub fn build_world(t: &CylinderTest, s: &Specimen) -> Result<(World, f64)> {
    build_world_with(t, s, true)
}

/// [`build_world`], bonded or not (the compaction's world is not).
fn build_world_with(t: &CylinderTest, s: &Specimen, bonded: bool) -> Result<(World, f64)> {
    let mut b = WorldBuilder::new();
    let mut particle = t.particle;
    particle.density_kg_m3 *= t.density_scale;
    let m = b.material(particle);
    let steel = b.material(t.plate);
    for (c, &r) in s.centers.iter().zip(&s.radii) {
        b.particle(ParticleSpec::new(Vec3::from(*c), r, m));
    }
    let (zmin, zmax) = s.z_range();
    // The thesis's 80 × 80 × 5 mm plates; wide enough for a larger disc on its side.
    let r_disc = t.specimen_radius_m;
    let half = match (t.loading, t.jaws) {
        (Loading::Uniaxial | Loading::Triaxial, _) => Vec3::new(40e-3, 40e-3, 2.5e-3),
        (Loading::Brazilian, Jaws::Flat) => Vec3::new(
            (1.2 * r_disc).max(40e-3),
            (0.6 * t.specimen_height_m).max(40e-3),
            2.5e-3,
        ),
        (Loading::Brazilian, Jaws::Curved) => Vec3::new(
            JAW_HALF_WIDTH_OVER_DISC * r_disc,
            (0.6 * t.specimen_height_m).max(40e-3),
            2.5e-3_f64.max(jaw_sagitta(r_disc)),
        ),
    };
    // A jaw's arc apex lies the sagitta inside its box: the box moves out by as much
    // so the apex touches the disc.
    let sag = if t.jaws == Jaws::Curved {
        jaw_sagitta(r_disc)
    } else {
        0.0
    };
    let jaw = |face: i8| (t.jaws == Jaws::Curved).then_some(isrm_jaw(r_disc, face).0);
    let mut plate_contact = t.plate_contact;
    if t.plate_springs == PlateSprings::BondEquivalent {
        plate_contact.stiffness = plate_penalty(&t.bond, t.particle_radius_m);
    }
    let mut bottom = Plate::new(
        "bottom",
        Vec3::new(0.0, 0.0, zmin - half.z + sag),
        half,
        PlateMotion::Fixed,
        steel,
    );
    bottom.contact = plate_contact;
    bottom.jaw = jaw(1);
    let mut top = Plate::new(
        "top",
        Vec3::new(0.0, 0.0, zmax + half.z - sag),
        half,
        PlateMotion::Velocity([0.0, 0.0, -t.loading_rate_m_s]),
        steel,
    );
    top.contact = plate_contact;
    top.jaw = jaw(-1);
    if t.jaws == Jaws::Curved {
        // The arc rises away from its apex, but less than a sphere beside the lowest
        // (highest) one may stand above it: each jaw moves back by its deepest
        // overlap, so it starts touching the specimen and overlapping none of it.
        // (The radial gap of a sphere off the apex grows by less than the move, so a
        // few moves take the overlap below a nanometre's thousandth.)
        for (plate, away) in [(&mut bottom, -1.0), (&mut top, 1.0)] {
            for _ in 0..8 {
                let view = plate.view();
                let overlap = s
                    .centers
                    .iter()
                    .zip(&s.radii)
                    .map(|(c, &r)| {
                        r - crate::engine::contact::sphere_plate(&Vec3::from(*c), &view).1
                    })
                    .fold(0.0, f64::max);
                if overlap <= 1e-12 {
                    break;
                }
                plate.center.z += away * overlap;
            }
        }
    }
    b.plate(bottom);
    b.plate(top);
    b.law = t.contact;
    b.bond = bonded.then_some(t.bond);
    b.effects = Effects {
        gravity: None,
        rotation: true,
        // No measurement of the test reads the particles' orientations.
        orientation: false,
        friction: true,
        rolling_resistance: t.contact.rolling_friction() > 0.0,
        twisting_resistance: t.contact.twisting_friction() > 0.0,
        bonds: bonded,
        local_damping: Some(t.local_damping),
        viscous_damping_per_s: None,
        plates: true,
    };
    b.time_step = TimeStep::Auto {
        safety: t.time_step_safety,
    };
    b.skin_m = Some(t.skin_over_radius * t.particle_radius_m);
    b.sanity = t.checks.clone();
    b.pair_source = t.pair_source;
    let mut w = b.build()?;
    if bonded && t.equalize_coordination {
        equalize_coordination(&mut w, &t.bond, zmin, zmax);
        w.set_time_step(TimeStep::Auto {
            safety: t.time_step_safety,
        })?;
    }
    if let Some(c) = &t.end_caps {
        strengthen_end_caps(&mut w, c, zmin, zmax);
    }
    Ok((w, zmax - zmin))
}

/// How far below the best-bonded tenth's coordination [`equalize_coordination`]
/// leaves a tenth (bonds per particle): every tenth then lies within this of the best,
/// so within ±0.05 of their mean.
pub const EQUALIZE_BELOW_BEST: f64 = 0.02;

/// Makes the bond coordination uniform along the axis: for each tenth of the height
/// between `zmin_m` and `zmax_m` whose bonds per particle fall more than
/// [`EQUALIZE_BELOW_BEST`] short of the best tenth's, bonds `params` between unbonded
/// candidate pairs with both particles in that tenth, least gap first (ties by pair),
/// until it is within [`EQUALIZE_BELOW_BEST`]. A flat end makes its tenth the least
/// bonded (its first layer has no neighbours beyond the face); the added bonds, at
/// gaps up to the skin, make up for it. The bonds form at the pair's distance (rest
/// length) with the stiffness the MAXGAP rule gives. Returns the bonds added and each
/// tenth's coordination after (a tenth whose candidates ran out stays short: the
/// summary's `bond_coordination_by_height` shows it). The time step is not
/// re-derived: the caller does it, as after [`World::add_bond`].
pub fn equalize_coordination(
    w: &mut World,
    params: &ParallelBond,
    zmin_m: f64,
    zmax_m: f64,
) -> (usize, [f64; 10]) {
    let l0 = zmax_m - zmin_m;
    let x = &w.state().position;
    let r = &w.model().radius;
    let slice: Vec<usize> = x.iter().map(|p| tenth_of_height(p.z, zmin_m, l0)).collect();
    let (particles, mut ends) = bond_ends_by_tenth(&slice, w.bonds().pairs.iter());
    let coordination = |ends: &[usize; 10]| -> [f64; 10] {
        std::array::from_fn(|s| ends[s] as f64 / particles[s].max(1) as f64)
    };
    let best = coordination(&ends)
        .iter()
        .zip(&particles)
        .filter(|(_, n)| **n > 0)
        .map(|(c, _)| *c)
        .fold(0.0, f64::max);
    let target = best - EQUALIZE_BELOW_BEST;
    let bonded: std::collections::HashSet<[u32; 2]> = w.bonds().pairs.iter().copied().collect();
    let mut candidates: Vec<(f64, [u32; 2])> = w
        .contacts()
        .pairs
        .iter()
        .filter(|p| !bonded.contains(*p) && slice[p[0] as usize] == slice[p[1] as usize])
        .map(|&[a, b]| {
            let (a_, b_) = (a as usize, b as usize);
            ((x[b_] - x[a_]).norm() - r[a_] - r[b_], [a, b])
        })
        .collect();
    candidates.sort_by(|p, q| p.0.total_cmp(&q.0).then(p.1.cmp(&q.1)));
    let mut new = Vec::new();
    for (_, [a, b]) in candidates {
        let s = slice[a as usize];
        if (ends[s] as f64) < target * particles[s] as f64 {
            ends[s] += 2;
            new.push([a as usize, b as usize]);
        }
    }
    w.add_bonds(&new, params);
    (new.len(), coordination(&ends))
}

/// Scales σ̄c and τ̄c of every bond whose midpoint lies within `c.thickness_m` of
/// the faces at `zmin_m` and `zmax_m` (the plates' faces) by `c.strength_factor`.
pub fn strengthen_end_caps(w: &mut World, c: &EndCaps, zmin_m: f64, zmax_m: f64) {
    for b in 0..w.bonds().len() {
        let x = &w.state().position;
        let pair = w.bonds().pairs[b];
        let z = 0.5 * (x[pair[0] as usize].z + x[pair[1] as usize].z);
        if z - zmin_m < c.thickness_m || zmax_m - z < c.thickness_m {
            let props = w.bonds().props()[b];
            w.set_bond_strengths(
                b,
                props.tensile_strength * c.strength_factor,
                props.shear_strength * c.strength_factor,
            );
        }
    }
}

/// Observer of a running test (progress bars, outputs).
pub trait Observer {
    /// Whether the driver asks the run to stop (polled after each record).
    fn stop_requested(&self) -> bool {
        false
    }
    /// Called after each record, with the peak stress so far (Pa) and the whole
    /// world where the run holds it: always on one process, not when split (a split
    /// run gathers for a record only what [`Record`] holds; frames get the whole
    /// world).
    fn record(&mut self, _w: Option<&World>, _r: &Record, _peak_pa: f64) -> Result<()> {
        Ok(())
    }
    /// Called when a VTK frame is due, with the whole world (one process).
    fn frame(&mut self, _w: &World, _r: &Record) -> Result<()> {
        Ok(())
    }
    /// Where the ranks of a split run write their pieces of the frame due now (asked
    /// on rank 0; `None`: no frame files). The ranks draw their pieces without a
    /// gather ([`crate::dist::DistWorld::frame_piece`]).
    fn frame_pieces(&mut self) -> Option<FramePieces> {
        None
    }
    /// Called on rank 0 once every rank has written its piece of the frame `at`
    /// (`time_s` its time), with rank 0's world and piece, whose arrays every piece
    /// has: the observer puts the pieces together.
    fn pieces_written(
        &mut self,
        _at: &FramePieces,
        _ranks: usize,
        _w: &World,
        _piece: &FramePiece,
        _time_s: f64,
    ) -> Result<()> {
        Ok(())
    }
    /// Called when a checkpoint is due (by [`CylinderTest::checkpoint_every_steps`] or
    /// [`CylinderTest::checkpoint_every_minutes`], on an interrupt, and once at the
    /// end with [`RunProgress::stopped`] set): the observer brings its outputs up to
    /// `p` and says where the checkpoint goes and what of `p` (and of its own state)
    /// it holds; the run then writes it with the world, which with `p` is everything
    /// needed to go on. Split, only rank 0's observer is asked, and no rank gathers
    /// the world for it ([`crate::lab::runner::Runner::save_checkpoint`]). Observers
    /// without files return `None`.
    fn checkpoint(&mut self, _p: &RunProgress) -> Result<Option<CheckpointFile>> {
        Ok(None)
    }
}

/// The checkpoint `obs` asks for at `p`, written by every rank of `w` together (the
/// other ranks' observers write nothing): rank 0's error from its outputs is returned
/// after the ranks have written, so no rank waits for it.
fn save_checkpoint<R: Runner>(w: &mut R, obs: &mut dyn Observer, p: &RunProgress) -> Result<()> {
    let (file, outputs) = match obs.checkpoint(p) {
        Ok(f) => (f, Ok(())),
        Err(e) => (None, Err(e)),
    };
    w.save_checkpoint(file)?;
    outputs
}

/// The frame due now: drawn whole by one process; split, each rank writes its piece
/// where rank 0's observer says and rank 0's observer puts them together, with no
/// gather ([`crate::dist::DistWorld::frame_piece`]). A rank that cannot write its
/// piece stops the run on every rank, naming itself.
fn draw_frame<R: Runner>(
    w: &mut R,
    obs: &mut dyn Observer,
    gauge: &LateralGauge,
    record: &dyn Fn(&Reading) -> Record,
) -> Result<()> {
    let Some(split) = w.frame_piece()? else {
        // One world: drawn whole.
        let whole = w.here();
        let r = record(&Reading::of(whole, gauge));
        obs.frame(whole, &r)?;
        return Ok(());
    };
    let at: Option<FramePieces> = w.share(Some(obs.frame_pieces()))?;
    let Some(at) = at else { return Ok(()) };
    let (rank, piece) = (split.rank, &split.piece);
    let written = crate::lab::cylinder_output::write_vtk_piece(
        w.here(),
        piece,
        &at.dir.join("vtk").join(at.particles(rank)),
        &at.dir.join("vtk").join(at.bonds(rank)),
    );
    if let Some(r) = w.first_failed(written.is_ok()) {
        return written.and(Err(DembondError::Other(format!(
            "rank {r} could not write its piece of VTK frame {} into {} (the output folder must be one every rank can write, as for a checkpoint's parts)",
            at.frame,
            at.dir.display()
        ))));
    }
    if rank == 0 {
        let here = w.here();
        obs.pieces_written(&at, split.ranks, here, piece, here.state().time_s)?;
    }
    Ok(())
}

/// The state of a compression run between two steps, apart from the world: with the
/// world, everything [`continue_run`] needs to go on as if it had never stopped.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunProgress {
    /// The test.
    pub test: CylinderTest,
    /// Steps of the loading run so far.
    pub step: u64,
    /// Records so far (every one was handed to the observer).
    pub records: Vec<Record>,
    /// Peak stress so far (Pa).
    pub peak: f64,
    /// Index of the peak record.
    pub peak_idx: usize,
    /// Largest kinetic energy up to the peak (J).
    pub max_ke_before_peak: f64,
    /// Steps between records.
    pub steps_per_record: u64,
    /// Steps to the maximum strain.
    pub max_steps: u64,
    /// Steps between VTK frames (`u64::MAX`: none).
    pub frame_every: u64,
    /// Initial specimen height L₀ (m).
    pub l0: f64,
    /// Initial cross-section A₀ (m²).
    pub area: f64,
    /// The lateral gauge.
    pub gauge: LateralGauge,
    /// Solid fraction of the specimen.
    pub packing_density: f64,
    /// Wall time of the packing (s).
    pub packing_wall_s: f64,
    /// Wall time of the loading before the current session (s).
    pub wall_s: f64,
    /// Why the run stopped, once it has (`None` while it can go on).
    pub stopped: Option<String>,
    /// The triaxial test's membrane (`None` for the other tests).
    pub membrane: Option<crate::lab::membrane::Membrane>,
    /// The top plate's z displacement when axial loading started (m): strains count
    /// from there (0 but after a triaxial test's confining stage).
    pub displacement_at_start_m: f64,
    /// Steps of the triaxial test's confining stage.
    pub consolidation_steps: u64,
}

impl Observer for () {}

/// A run that writes nothing and stops when the flag is set.
impl Observer for crate::lab::StopFlag {
    fn stop_requested(&self) -> bool {
        self.requested()
    }
}

/// The result of a run.
pub struct Outcome {
    /// The records.
    pub records: Vec<Record>,
    /// The summary.
    pub summary: Summary,
    /// The world at the end: the whole world for one process, this rank's part when
    /// split (the summary and the pictures read `end`, which needs no gather).
    pub world: World,
    /// What the summary and the crack pictures read of the whole world at the end.
    pub end: EndOfRun,
    /// The gauge.
    pub gauge: LateralGauge,
}

/// Runs a test on a specimen to the stop rule.
pub fn run(t: &CylinderTest, s: &Specimen, obs: &mut dyn Observer) -> Result<Outcome> {
    let (w, p) = start(t, s)?;
    continue_run(w, p, obs)
}

/// [`run`] with the world split over the ranks of `comm` ([`crate::dist`]): every
/// rank calls it with the same test, rank 0 with the specimen and the others with
/// `None`. Rank 0 builds the world and hands each rank its part
/// ([`crate::dist::DistWorld::from_root`]), so no other rank holds the whole; rank 0
/// measures and hands `obs` the records, frames and checkpoints (give the others an
/// observer that writes nothing). The records are those of [`run`], bit for bit.
pub fn run_split<C: crate::dist::Comm>(
    t: &CylinderTest,
    s: Option<&Specimen>,
    comm: C,
    opts: crate::dist::DistOptions,
    obs: &mut dyn Observer,
) -> Result<Outcome> {
    let (world, l0) = match s.map(|s| build_world(t, s)).transpose() {
        Ok(Some((w, l0))) => (Ok(Some(w)), Some(l0)),
        Ok(None) => (Ok(None), None),
        Err(e) => (Err(e), None),
    };
    let d = crate::dist::DistWorld::from_root(world, comm, opts)?;
    let mut r = crate::lab::runner::SplitRunner::new(d);
    // What the run reads of rank 0's specimen: its height, solid fraction and the
    // time its packing took.
    let (l0, density, wall_s) = r.share(s.zip(l0).map(|(s, l0)| (l0, s.density, s.wall_s)))?;
    let s = Specimen {
        density,
        wall_s,
        ..Default::default()
    };
    let p = prepare(&mut r, t, &s, l0)?;
    continue_on(r, p, obs)
}

/// Builds the world of a test and the state of a run that has not taken a step yet
/// (a triaxial test's confining stage done).
pub fn start(t: &CylinderTest, s: &Specimen) -> Result<(World, RunProgress)> {
    let (mut w, l0) = build_world(t, s)?;
    let p = prepare(&mut w, t, s, l0)?;
    Ok((w, p))
}

/// The state of a run on the freshly built world `w` of height `l0` (m), after a
/// triaxial test's confining stage, which it runs.
fn prepare<R: Runner>(
    w: &mut R,
    t: &CylinderTest,
    s: &Specimen,
    mut l0: f64,
) -> Result<RunProgress> {
    let area = t.stress_area_m2();
    let membrane = (t.loading == Loading::Triaxial).then(|| {
        crate::lab::membrane::Membrane::new(
            t.confining_pa,
            t.specimen_radius_m,
            l0,
            t.particle_radius_m,
        )
    });
    let mut consolidation_steps = 0;
    if let Some(m) = &membrane
        && m.pressure_pa > 0.0
    {
        consolidation_steps = consolidate(w, m, t, area)?;
        let (zb, zt) = faces_z(w.plates());
        l0 = zt - zb;
    }
    let z0 = faces_z(w.plates()).0;
    // The gauge's particles are chosen on the whole world (rank 0's, when split).
    let gauge = w.measured()?.map(|whole| {
        let (x, r) = (&whole.state().position, &whole.model().radius);
        match t.loading {
            Loading::Uniaxial | Loading::Triaxial => {
                LateralGauge::new(x, r, t.specimen_radius_m, z0, z0 + l0)
            }
            Loading::Brazilian => LateralGauge::across_disc(x, r, z0, z0 + l0),
        }
    });
    let gauge = w.share(gauge)?;
    let dt = w.dt();
    let displacement_at_start_m = w.plates()[1].displacement.z;
    let steps_per_record = ((t.record_strain * l0 / t.loading_rate_m_s) / dt)
        .ceil()
        .max(1.0) as u64;
    let max_steps_f = (t.max_strain * l0 / t.loading_rate_m_s) / dt;
    // Limits on the estimates, before the first step (`--density-scale 1e-9` hung).
    let limits = crate::limits::current();
    limits.check_steps(
        "steps to max_strain (max_strain × height / rate / dt)",
        max_steps_f,
    )?;
    let records = max_steps_f / steps_per_record as f64;
    let frames = (t.vtk_frames as f64).min(max_steps_f);
    limits.check_output(
        "outputs (stress_strain.csv records and VTK frames)",
        records * 400.0 + frames * w.particles() as f64 * 300.0,
    )?;
    let max_steps = max_steps_f.ceil() as u64 + 1;
    let frame_every = if t.vtk_frames > 0 {
        (max_steps / t.vtk_frames as u64).max(1)
    } else {
        u64::MAX
    };
    Ok(RunProgress {
        test: t.clone(),
        step: 0,
        records: Vec::new(),
        peak: 0.0,
        peak_idx: 0,
        max_ke_before_peak: 0.0,
        steps_per_record,
        max_steps,
        frame_every,
        l0,
        area,
        gauge,
        packing_density: s.density,
        packing_wall_s: s.wall_s,
        wall_s: 0.0,
        stopped: None,
        membrane,
        displacement_at_start_m,
        consolidation_steps,
    })
}

/// The bottom and top plates' faces (m): [`bottom_face_z`], [`top_face_z`].
fn faces_z(plates: &[Plate]) -> (f64, f64) {
    let (b, t) = (&plates[0], &plates[1]);
    (
        b.center.z + b.half_extents.z - jaw_depth(b),
        t.center.z - t.half_extents.z + jaw_depth(t),
    )
}

/// Sets the membrane's forces for the world's current state (the triaxial test's
/// loads), reusing the world's external-force buffer.
pub(crate) fn apply_membrane(
    w: &mut World,
    m: &crate::lab::membrane::Membrane,
    cells: &mut Vec<(f64, u32)>,
) {
    let (force, torque) = w.take_external_loads();
    let mut force = force.unwrap_or_else(|| vec![Vec3::zeros(); w.len()]);
    let (zb, zt) = (bottom_face_z(w), top_face_z(w));
    m.apply(
        &w.state().position,
        &w.model().radius,
        zb,
        zt,
        &mut force,
        cells,
    );
    w.set_external_loads(Some(force), torque);
}

/// Holds the top plate at `target_n` by a servo: full speed, `rate_m_s`, at a 200 %
/// force error (see [`consolidate`] for why so soft).
fn servo_top_plate<R: Runner>(w: &mut R, target_n: f64, rate_m_s: f64) {
    w.set_plate_motion(
        1,
        PlateMotion::ForceControlled {
            axis: 2,
            target_force_n: target_n,
            gain_m_per_n_s: rate_m_s / (2.0 * target_n),
            max_speed_m_s: rate_m_s,
        },
    );
}

/// The top plate's top speed in a [`Compaction`] (m/s): the default preset's loading
/// rate, whatever the test's, so that the packing does not depend on the rate it is
/// then loaded at (at 0.05 mm/ms the compaction took twice as long and ended 0.08 %
/// less dense).
const COMPACTION_SERVO_SPEED_M_S: f64 = 0.3;

/// The steps over which [`consolidate`] ramps the confining pressure up: 20 times the
/// time a compression wave takes along the specimen, L / √(E/ρ) with the particles' E
/// and (scaled) density (the default specimen: 80 mm / 4,475 m/s = 17.9 µs, 433 steps
/// of 4.13e-8 s, so a ramp of 8,656 steps).
pub fn confining_ramp_steps(t: &CylinderTest, height_m: f64, dt_s: f64) -> u64 {
    let c = (t.particle.young_modulus_pa / (t.particle.density_kg_m3 * t.density_scale)).sqrt();
    ((CONFINING_RAMP_TRANSITS * height_m / c / dt_s).ceil() as u64).max(1)
}

/// Wave transits over which the confining pressure is ramped up.
const CONFINING_RAMP_TRANSITS: f64 = 20.0;

/// The most steps a [`Compaction`] may take (the default specimen's plates held the
/// pressure within 2 % after about 30,000 steps).
const COMPACTION_MAX_STEPS: u64 = 2_000_000;

/// The triaxial test's first stage: the membrane's pressure and the top plate's
/// target p A₀ ramped up together from zero over [`confining_ramp_steps`], then held
/// until both plates' forces stay within 1 % of p A₀ for 200 steps. The top plate then
/// moves at the loading rate. The servo's speed is capped at the loading rate and
/// reaches it at a 200 % force error: a stiffer servo (full speed at 5 %) rang with the
/// specimen's stress waves and never settled at 5 MPa on the quick specimen. Returns
/// the steps taken; an error if the specimen has not settled within four times the
/// steps the axial loading may take.
///
/// Why the ramp: put on at once, 10 MPa is a shock. Its stress wave broke 1,859 of the
/// fc 40 calibration's 18,455 bonds (docs/lab.md) before the axial loading began;
/// ramped, 351.
fn consolidate<R: Runner>(
    w: &mut R,
    m: &crate::lab::membrane::Membrane,
    t: &CylinderTest,
    area: f64,
) -> Result<u64> {
    let target = m.pressure_pa * area;
    let (zb, zt) = faces_z(w.plates());
    let l0 = zt - zb;
    let ramp = confining_ramp_steps(t, l0, w.dt());
    let max_steps =
        ramp + 4 * (((t.max_strain * l0 / t.loading_rate_m_s) / w.dt()).ceil() as u64 + 1);
    let mut cells = Vec::new();
    let mut steps = 0;
    while steps < ramp {
        let f = (steps + 1) as f64 / ramp as f64;
        servo_top_plate(w, f * target, t.loading_rate_m_s);
        let part = crate::lab::membrane::Membrane {
            pressure_pa: f * m.pressure_pa,
            ..*m
        };
        w.apply_membrane(&part, &mut cells);
        w.step()?;
        steps += 1;
    }
    servo_top_plate(w, target, t.loading_rate_m_s);
    let no_rest = |_: &mut R| true;
    if !hold_at_pressure(
        w, m, target, 0.01, no_rest, max_steps, &mut steps, &mut cells,
    )? {
        return Err(DembondError::Other(format!(
            "confining_pa = {}: the specimen did not settle at that pressure within {steps} steps (top plate {:.4e} N, bottom {:.4e} N, target {target:.4e} N)",
            m.pressure_pa,
            w.plates()[1].reaction.z,
            -w.plates()[0].reaction.z
        )));
    }
    w.set_plate_motion(1, PlateMotion::Velocity([0.0, 0.0, -t.loading_rate_m_s]));
    Ok(steps)
}

/// Steps `w` with the membrane `m` on and the top plate's servo at `target_n` until both
/// plates' forces have stayed within `band` × `target_n` for 200 steps (and, with
/// `resting` true, looked at every 20 of those steps: [`at_rest`] is a pass over every
/// particle and contact). `steps` counts on from its value; false if it reaches
/// `max_steps` first.
#[allow(clippy::too_many_arguments)]
fn hold_at_pressure<R: Runner>(
    w: &mut R,
    m: &crate::lab::membrane::Membrane,
    target_n: f64,
    band: f64,
    mut resting: impl FnMut(&mut R) -> bool,
    max_steps: u64,
    steps: &mut u64,
    cells: &mut Vec<(f64, u32)>,
) -> Result<bool> {
    let mut settled = 0;
    while settled < 200 {
        if *steps >= max_steps {
            return Ok(false);
        }
        w.apply_membrane(m, cells);
        w.step()?;
        *steps += 1;
        let close = |f: f64| (f - target_n).abs() < band * target_n;
        let holds = close(w.plates()[1].reaction.z) && close(-w.plates()[0].reaction.z);
        settled = if holds && (settled % 20 != 0 || resting(w)) {
            settled + 1
        } else {
            0
        };
    }
    Ok(true)
}

/// Whether `w`'s kinetic energy is below 1 % of its contacts' strain energy.
fn at_rest(w: &mut World) -> bool {
    let e = w.energies();
    e.kinetic_j() < 1e-2 * e.contact_strain_j
}

/// The isotropic compaction of [`Compaction`] on the packing `centers`, `radii`
/// (the packer's frame, axis z, base at z = 0): the centres in equilibrium at the
/// pressure, base again at z = 0, and the volume they then fill (m³: the plates' gap
/// × π × the square of the mantle's mean radius).
fn compact(
    t: &CylinderTest,
    centers: &[[f64; 3]],
    radii: &[f64],
    c: &Compaction,
) -> Result<(Vec<[f64; 3]>, f64)> {
    let mut tc = t.clone();
    // Axis z and the cross-section π R² whatever the test (a Brazilian disc is turned
    // after it).
    tc.loading = Loading::Triaxial;
    tc.jaws = Jaws::Flat;
    tc.end_caps = None;
    tc.plate_contact.friction = 0.0;
    let s = Specimen {
        centers: centers.to_vec(),
        radii: radii.to_vec(),
        density: 0.0,
        wall_s: 0.0,
    };
    let (mut w, l0) = build_world_with(&tc, &s, false)?;
    let m = crate::lab::membrane::Membrane::new(
        c.pressure_pa,
        tc.specimen_radius_m,
        l0,
        tc.particle_radius_m,
    );
    let area = tc.stress_area_m2();
    let target = c.pressure_pa * area;
    servo_top_plate(&mut w, target, COMPACTION_SERVO_SPEED_M_S);
    let mut cells = Vec::new();
    let mut steps = 0u64;
    if !hold_at_pressure(
        &mut w,
        &m,
        target,
        0.02,
        at_rest,
        COMPACTION_MAX_STEPS,
        &mut steps,
        &mut cells,
    )? {
        return Err(DembondError::Other(format!(
            "compaction.pressure_pa = {}: the packing did not come to rest at that pressure within {steps} steps",
            c.pressure_pa
        )));
    }
    let (zb, zt) = (bottom_face_z(&w), top_face_z(&w));
    let x = &w.state().position;
    let r = &w.model().radius;
    // The mantle's radius: the mean over the membrane's sectors (about one diameter
    // wide) of each sector's farthest reach (one sphere squeezed out between two the
    // membrane pressed stood 0.29 mm proud on the quick specimen).
    let sectors = m.n_theta;
    let mut reach = vec![0.0f64; sectors];
    for (p, &r) in x.iter().zip(r) {
        let a = p.y.atan2(p.x) + std::f64::consts::PI;
        let k = ((a / std::f64::consts::TAU * sectors as f64) as usize).min(sectors - 1);
        reach[k] = reach[k].max((p.x * p.x + p.y * p.y).sqrt() + r);
    }
    let radius = reach.iter().sum::<f64>() / sectors as f64;
    let volume = std::f64::consts::PI * radius * radius * (zt - zb);
    let out = x.iter().map(|p| [p.x, p.y, p.z - zb]).collect();
    Ok((out, volume))
}

/// Runs to the stop rule from where `p` left off (a fresh [`start`] or a checkpoint):
/// the records, frames and final state are those of an uninterrupted run.
pub fn continue_run(w: World, p: RunProgress, obs: &mut dyn Observer) -> Result<Outcome> {
    continue_on(w, p, obs)
}

/// [`continue_run`] on any [`Runner`]: one world, or a world split over ranks (then
/// every rank runs this with the same progress; rank 0 measures, writes and decides,
/// the others only step).
pub fn continue_on<R: Runner>(
    mut w: R,
    mut p: RunProgress,
    obs: &mut dyn Observer,
) -> Result<Outcome> {
    if let Some(why) = &p.stopped {
        return Err(DembondError::Other(format!(
            "the run has already stopped ({why}): nothing to continue"
        )));
    }
    let t = p.test.clone();
    let (l0, area) = (p.l0, p.area);
    let mut stop_reason = String::from("max strain reached");
    let t0 = Instant::now();
    let ckpt_every = std::time::Duration::from_secs_f64(t.checkpoint_every_minutes * 60.0);
    let mut last_ckpt = Instant::now();
    // A resumed run, or one that wrote a checkpoint, marks its last one as stopped.
    let mut checkpointed = p.step > 0;
    let brazilian = t.loading == Loading::Brazilian;
    // The triaxial test's deviator: the confining pressure off both plates' stresses.
    let confining = if t.loading == Loading::Triaxial {
        t.confining_pa
    } else {
        0.0
    };
    let start_z = p.displacement_at_start_m;
    let membrane = p.membrane.clone();
    let mut cells = Vec::new();
    let compact = p.gauge.compact();
    let record = |m: &Reading| -> Record {
        let top = &m.plates[1];
        let bottom = &m.plates[0];
        let (er, eh, es) = m.strains;
        // A disc loaded across its diameter has no volumetric strain from two
        // diameters: NaN, not a number that looks like one.
        let ev = if brazilian { f64::NAN } else { eh - 2.0 * er };
        let (bt, bs) = m.broken;
        Record {
            time_s: m.time_s,
            axial_strain: -(top.displacement.z - start_z) / l0,
            stress_pa: top.reaction.z / area - confining,
            stress_bottom_pa: -bottom.reaction.z / area - confining,
            radial_strain: er,
            gauge_axial_strain: eh,
            radial_strain_surface: es,
            volumetric_strain: ev,
            broken_tension: bt,
            broken_shear: bs,
            kinetic_energy_j: m.kinetic_j,
            plate_work_j: m.plate_work_j,
        }
    };
    while p.step < p.max_steps {
        // The steps up to the next one that records, writes a frame or checkpoints
        // by count, run at once (a split world overlaps their ghost updates with
        // their passes); the membrane's loads are set at every step.
        let n = if let Some(m) = &membrane {
            w.apply_membrane(m, &mut cells);
            1
        } else {
            steps_to_next(
                p.step,
                &[p.steps_per_record, p.frame_every, t.checkpoint_every_steps],
            )
            .min(p.max_steps - p.step)
        };
        w.run(n)?;
        p.step += n;
        let mut interrupted = false;
        if p.step.is_multiple_of(p.steps_per_record) {
            let mut stop = false;
            // Counted over every rank: a split run's measured particles carry no bonds.
            let intact = w.bonds_intact();
            if let Some(m) = w.read(&p.gauge, &compact)? {
                let r = record(&m);
                if r.stress_pa > p.peak {
                    p.peak = r.stress_pa;
                    p.peak_idx = p.records.len();
                    p.max_ke_before_peak = p.max_ke_before_peak.max(r.kinetic_energy_j);
                }
                p.records.push(r);
                obs.record(w.held(), &r, p.peak)?;
                // A peak of a bonded material comes with broken bonds: the dips of the
                // first stress waves (none broken) do not count.
                let broken = r.broken_tension + r.broken_shear;
                let min_broken = 10.max(intact / 500);
                stop = broken >= min_broken
                    && p.records.len() > p.peak_idx + 1
                    && r.stress_pa < t.stop_below_peak * p.peak;
                interrupted = obs.stop_requested();
            }
            if w.agree(stop) {
                stop_reason = format!("stress fell below {} × peak", t.stop_below_peak);
                break;
            }
            interrupted = w.agree(interrupted);
        }
        if p.step.is_multiple_of(p.frame_every) {
            draw_frame(&mut w, obs, &p.gauge, &record)?;
        }
        let by_steps =
            t.checkpoint_every_steps > 0 && p.step.is_multiple_of(t.checkpoint_every_steps);
        // By rank 0's clock, read at record steps: every rank checkpoints at the same
        // step, without a collective in every step.
        let by_clock = t.checkpoint_every_minutes > 0.0
            && p.step.is_multiple_of(p.steps_per_record)
            && w.agree(last_ckpt.elapsed() >= ckpt_every);
        let due = by_steps || by_clock;
        if due || interrupted {
            let before = p.wall_s;
            p.wall_s = before + t0.elapsed().as_secs_f64();
            save_checkpoint(&mut w, obs, &p)?;
            p.wall_s = before;
            last_ckpt = Instant::now();
            checkpointed = true;
        }
        if interrupted {
            stop_reason = "interrupted".into();
            break;
        }
    }
    let wall = p.wall_s + t0.elapsed().as_secs_f64();
    if checkpointed && stop_reason != "interrupted" {
        // The last checkpoint says the run is over, so it is not resumed past its end.
        p.wall_s = wall;
        p.stopped = Some(stop_reason.clone());
        save_checkpoint(&mut w, obs, &p)?;
    }
    let stages = w.stage_seconds();
    let ranks = w.balance();
    // What the summary and the crack pictures read of the whole world, without a
    // gather when split.
    let end = EndOfRun::read(w.reductions(), l0)?;
    let step = w.here().state().step;
    let dt = w.dt();
    let pair_list_updates = w.here().pair_list_updates();
    let w = w.into_world()?;
    let s = Specimen {
        density: p.packing_density,
        wall_s: p.packing_wall_s,
        ..Default::default()
    };
    let mut summary = summarize(
        &t,
        &s,
        &end,
        (dt, step),
        &p.records,
        p.peak_idx,
        p.max_ke_before_peak,
        wall,
        stop_reason,
    );
    summary.initial_height_m = l0;
    let z0 = bottom_face_z(&w);
    let (hist, near) = crack_distribution(&end.broken, z0, l0, t.particle_radius_m);
    summary.broken_bonds_by_height = hist;
    summary.broken_bonds_near_plates_fraction = near;
    summary.bond_coordination_by_height = end.coordination_by_height;
    summary.peak_load_n = (summary.peak_stress_pa + confining) * area;
    summary.broken_bonds_central_band_fraction = match t.loading {
        Loading::Brazilian => central_band_fraction(&end.broken, t.specimen_radius_m),
        Loading::Uniaxial | Loading::Triaxial => f64::NAN,
    };
    summary.confining_pa = confining;
    summary.consolidation_steps = p.consolidation_steps;
    summary.stage_wall_s = stages;
    // Split: every rank's own lists' updates, summed (each rank rebuilds its own).
    summary.pair_list_updates = if ranks.is_empty() {
        pair_list_updates
    } else {
        ranks
            .iter()
            .fold(PairListUpdates::default(), |a, r| a + r.pair_list_updates)
    };
    summary.ranks = ranks;
    Ok(Outcome {
        records: p.records,
        summary,
        world: w,
        end,
        gauge: p.gauge,
    })
}

#[allow(clippy::too_many_arguments)]
fn summarize(
    t: &CylinderTest,
    s: &Specimen,
    end: &EndOfRun,
    (dt, step): (f64, u64),
    records: &[Record],
    peak_idx: usize,
    max_ke: f64,
    wall: f64,
    stop_reason: String,
) -> Summary {
    let mut sm = Summary {
        test: Some(t.clone()),
        particles: end.particles,
        bonds: end.bonds_intact + end.broken.len(),
        packing_density: s.density,
        dt_s: dt,
        critical_dt_s: end.critical.critical_s,
        critical_gershgorin_dt_s: end.critical.gershgorin_s,
        critical_limit: end.critical.limit.clone(),
        time_step_above_critical: dt > end.critical.critical_s,
        warnings: end.warnings.clone(),
        contact_steps: end.contact_durations.report(),
        steps: step,
        packing_wall_s: s.wall_s,
        wall_s: wall,
        particle_steps_per_s: end.particles as f64 * step as f64 / wall,
        threads: rayon::current_num_threads(),
        stop_reason,
        max_kinetic_energy_before_peak_j: max_ke,
        ..Default::default()
    };
    sm.mean_bond_coordination = 2.0 * sm.bonds as f64 / end.particles.max(1) as f64;
    let (bt, bs) = crate::engine::bond::count_by_mode(&end.broken);
    sm.broken_bonds_tension = bt;
    sm.broken_bonds_shear = bs;
    if records.is_empty() {
        return sm;
    }
    let p = &records[peak_idx];
    sm.peak_stress_pa = p.stress_pa;
    sm.strain_at_peak = p.axial_strain;
    sm.plate_force_imbalance_at_peak = p.plate_force_imbalance();
    let pre = &records[..=peak_idx];
    sm.bottom_plate_peak_stress_pa = pre.iter().map(|r| r.stress_bottom_pa).fold(0.0, f64::max);
    sm.plate_force_imbalance_rms = plate_force_imbalance_rms(pre, p.stress_pa);
    sm.kinetic_over_work_at_peak = if p.plate_work_j > 0.0 {
        p.kinetic_energy_j / p.plate_work_j
    } else {
        f64::NAN
    };
    let stress: Vec<f64> = pre.iter().map(|r| r.stress_pa).collect();
    let s40 = 0.4 * p.stress_pa;
    let col = |f: fn(&Record) -> f64| pre.iter().map(f).collect::<Vec<f64>>();
    let strain = col(|r| r.axial_strain);
    let er = col(|r| r.radial_strain);
    let eh = col(|r| r.gauge_axial_strain);
    let es = col(|r| r.radial_strain_surface);
    if t.loading == Loading::Brazilian {
        // σt over δ/D is not a modulus, and the disc has no Poisson's ratio from
        // two diameters without a model of its stress field.
        sm.young_modulus_pa = f64::NAN;
        sm.poisson_ratio = f64::NAN;
        sm.poisson_ratio_surface = f64::NAN;
        return sm;
    }
    if let Some(e40) = at_first_crossing(&stress, &strain, s40) {
        sm.young_modulus_pa = s40 / e40;
    }
    if let (Some(r40), Some(h40)) = (
        at_first_crossing(&stress, &er, s40),
        at_first_crossing(&stress, &eh, s40),
    ) {
        sm.poisson_ratio = r40 / h40;
        sm.poisson_ratio_surface = slope_through_origin(&eh, &es, h40).unwrap_or(f64::NAN);
    }
    sm
}

/// Steps from `step` to the next multiple of any of `periods` (0: none), at least 1.
fn steps_to_next(step: u64, periods: &[u64]) -> u64 {
    periods
        .iter()
        .filter(|&&e| e > 0)
        .map(|&e| e - step % e)
        .min()
        .unwrap_or(u64::MAX)
}
