//! Outputs of a compression test: the stress–strain CSV (written as the run goes),
//! VTK frames, and at the end the summary JSON, plots and crack-pattern pictures.
//!
//! Files in the output folder:
//! - `stress_strain.csv`: one record per line (see [`HEADER`]), rewritten atomically
//!   after each batch of records (never torn; see [`super::cylinder_checkpoint`]);
//! - `checkpoint.bin`: the latest checkpoint ([`super::cylinder_checkpoint`]);
//! - `summary.json`: [`super::cylinder::Summary`];
//! - `stress_strain.{png,svg}`, `volumetric_strain.{png,svg}`, `broken_bonds.{png,svg}`;
//! - `section_axial_displacement.{png,svg}`, `section_lateral_displacement.{png,svg}`:
//!   the particles of a vertical mid-section (|y| < one radius) coloured by displacement
//!   (the thesis's Figures 28–35);
//! - `broken_bonds_section.{png,svg}` (the mid-slab) and `broken_bonds_projection.{png,svg}`
//!   (every broken bond projected on the x–z plane), coloured by mode;
//! - `vtk/particles_NNNN.vtp`, `vtk/bonds_NNNN.vtp` and `particles.pvd`, `bonds.pvd`;
//!   a run split over ranks writes each frame as pieces, one per rank
//!   (`vtk/particles_NNNN_R.vtp`, `vtk/bonds_NNNN_R.vtp`, each with the particles'
//!   whole-world numbers, `id`), put together by `vtk/particles_NNNN.pvtp` and
//!   `vtk/bonds_NNNN.pvtp`, which the collections list.

use super::cylinder::{Observer, Outcome, Record, RunProgress};
use super::cylinder_checkpoint::{self as ckpt, WholeCsv};
use crate::dist::FramePiece;
use crate::dist::frame::PieceGeometry;
use crate::engine::bond::FailureMode;
use crate::engine::state::Vec3;
use crate::engine::world::World;
use crate::error::{DembondError, Result};
use crate::io::plot::{
    BondPicture, Colormap, Disc, LegendPos, LineChart, SectionPicture, Segment, Series,
};
use crate::io::vtk::{self, DataArray, PvdCollection};
use crate::io::write_json;
use crate::lab::end_of_run::EndOfRun;
use crate::lab::runner::CheckpointFile;
use std::path::{Path, PathBuf};

/// Columns of `stress_strain.csv`.
pub const HEADER: [&str; 12] = [
    "time_s",
    "axial_strain",
    "stress_pa",
    "stress_bottom_pa",
    "radial_strain",
    "gauge_axial_strain",
    "radial_strain_surface",
    "volumetric_strain",
    "broken_tension",
    "broken_shear",
    "kinetic_energy_j",
    "plate_work_j",
];

fn io(context: &str, path: &Path) -> impl FnOnce(std::io::Error) -> DembondError {
    let context = format!("{context} {}", path.display());
    move |source| DembondError::Io { context, source }
}

/// A progress callback: the record and the peak stress so far (Pa).
pub type ProgressFn = Box<dyn FnMut(&Record, f64)>;

/// Writes a test's outputs into a folder while it runs.
pub struct FileObserver {
    dir: PathBuf,
    csv: WholeCsv,
    frame: usize,
    particles_pvd: PvdCollection,
    bonds_pvd: PvdCollection,
    /// Progress callback after each record (strain, stress, broken, peak).
    pub progress: Option<ProgressFn>,
    /// Stop request polled after each record.
    pub stop: crate::lab::StopFlag,
}

impl FileObserver {
    /// Creates the folder and the CSV (a checkpoint left by an earlier run is removed).
    pub fn create(dir: &Path) -> Result<Self> {
        std::fs::create_dir_all(dir.join("vtk")).map_err(io("creating", dir))?;
        crate::engine::checkpoint::remove(&dir.join(ckpt::CHECKPOINT_FILE))?;
        let csv_path = dir.join("stress_strain.csv");
        let csv = WholeCsv::create(&csv_path, &HEADER, 50).map_err(io("creating", &csv_path))?;
        let particles_pvd =
            PvdCollection::create(dir.join("particles.pvd")).map_err(io("creating", dir))?;
        let bonds_pvd =
            PvdCollection::create(dir.join("bonds.pvd")).map_err(io("creating", dir))?;
        Ok(FileObserver {
            dir: dir.to_path_buf(),
            csv,
            frame: 0,
            particles_pvd,
            bonds_pvd,
            progress: None,
            stop: crate::lab::StopFlag::new(),
        })
    }

    /// Reopens the outputs of a run for resuming from a checkpoint taken at time
    /// `time_s` after `records` and `frames` VTK frames: the CSV is rewritten with
    /// exactly those records, the PVD collections keep the frames up to `time_s` (there
    /// must be `frames` of them), and leftovers of killed atomic writes are removed.
    pub fn reopen(dir: &Path, records: &[Record], frames: u64, time_s: f64) -> Result<Self> {
        ckpt::remove_stale_temporaries(dir);
        ckpt::remove_stale_temporaries(&dir.join("vtk"));
        std::fs::create_dir_all(dir.join("vtk")).map_err(io("creating", dir))?;
        let csv_path = dir.join("stress_strain.csv");
        let rows: Vec<[f64; 12]> = records.iter().map(record_values).collect();
        let csv = WholeCsv::with_records(&csv_path, &HEADER, 50, rows.iter().map(|r| &r[..]))
            .map_err(io("rewriting", &csv_path))?;
        let pvd = |name: &str| -> Result<PvdCollection> {
            let p = dir.join(name);
            let mut c = PvdCollection::load(&p).map_err(io("reading", &p))?;
            c.retain_until(time_s).map_err(io("rewriting", &p))?;
            if c.entries().len() as u64 != frames {
                return Err(DembondError::Other(format!(
                    "{}: {} frames up to t = {time_s:e} s, the checkpoint wrote {frames}",
                    p.display(),
                    c.entries().len()
                )));
            }
            Ok(c)
        };
        let particles_pvd = pvd("particles.pvd")?;
        let bonds_pvd = pvd("bonds.pvd")?;
        Ok(FileObserver {
            dir: dir.to_path_buf(),
            csv,
            frame: frames as usize,
            particles_pvd,
            bonds_pvd,
            progress: None,
            stop: crate::lab::StopFlag::new(),
        })
    }

    /// Flushes the CSV.
    pub fn flush(&mut self) -> Result<()> {
        let p = self.dir.join("stress_strain.csv");
        self.csv.flush().map_err(io("writing", &p))
    }
}

/// The record as CSV values, in [`HEADER`] order.
pub fn record_values(r: &Record) -> [f64; 12] {
    [
        r.time_s,
        r.axial_strain,
        r.stress_pa,
        r.stress_bottom_pa,
        r.radial_strain,
        r.gauge_axial_strain,
        r.radial_strain_surface,
        r.volumetric_strain,
        r.broken_tension as f64,
        r.broken_shear as f64,
        r.kinetic_energy_j,
        r.plate_work_j,
    ]
}

impl Observer for FileObserver {
    fn stop_requested(&self) -> bool {
        self.stop.requested()
    }
    fn record(&mut self, _w: Option<&World>, r: &Record, peak: f64) -> Result<()> {
        let p = self.dir.join("stress_strain.csv");
        self.csv
            .append(&record_values(r))
            .map_err(io("writing", &p))?;
        if let Some(f) = self.progress.as_mut() {
            f(r, peak);
        }
        Ok(())
    }

    fn frame(&mut self, w: &World, r: &Record) -> Result<()> {
        let name_p = format!("vtk/particles_{:04}.vtp", self.frame);
        let name_b = format!("vtk/bonds_{:04}.vtp", self.frame);
        write_vtk_frame(w, &self.dir.join(&name_p), &self.dir.join(&name_b))?;
        self.particles_pvd
            .push(r.time_s, &name_p)
            .map_err(io("writing", &self.dir))?;
        self.bonds_pvd
            .push(r.time_s, &name_b)
            .map_err(io("writing", &self.dir))?;
        self.frame += 1;
        Ok(())
    }

    fn frame_pieces(&mut self) -> Option<FramePieces> {
        Some(FramePieces {
            dir: self.dir.clone(),
            frame: self.frame,
        })
    }

    fn pieces_written(
        &mut self,
        at: &FramePieces,
        ranks: usize,
        w: &World,
        piece: &FramePiece,
        time_s: f64,
    ) -> Result<()> {
        write_piece_index(at, ranks, w, piece)?;
        self.particles_pvd
            .push(time_s, at.particles_index())
            .map_err(io("writing", &self.dir))?;
        self.bonds_pvd
            .push(time_s, at.bonds_index())
            .map_err(io("writing", &self.dir))?;
        self.frame += 1;
        Ok(())
    }

    fn checkpoint(&mut self, p: &RunProgress) -> Result<Option<CheckpointFile>> {
        ckpt::observer_checkpoint(&self.dir, &mut self.csv, self.frame as u64, p).map(Some)
    }
}

/// Writes one VTK frame: particles with radius, displacement, velocity and broken-bond
/// count; bonds as lines, intact (state 0) and broken (1 tension, 2 shear).
pub fn write_vtk_frame(w: &World, particles: &Path, bonds: &Path) -> Result<()> {
    FrameArrays::of(w, &FramePiece::whole(w), false).write(particles, bonds, true)
}

/// Writes this rank's piece of a split run's frame ([`FramePiece`] of its world `w`):
/// [`write_vtk_frame`]'s arrays for the particles it owns, with their whole-world
/// numbers (`id`), and the bonds it draws.
pub fn write_vtk_piece(
    w: &World,
    piece: &FramePiece,
    particles: &Path,
    bonds: &Path,
) -> Result<()> {
    FrameArrays::of(w, piece, true).write(particles, bonds, false)
}

/// The files of one frame of a split run, relative to the output folder: each rank's
/// pieces and the `.pvtp` files that put them together.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FramePieces {
    /// The output folder (shared with the other ranks as the OS's bytes).
    #[serde(with = "crate::dist::os_path")]
    pub dir: PathBuf,
    /// The frame's number.
    pub frame: usize,
}

impl FramePieces {
    /// Rank `rank`'s particle piece (`particles_NNNN_R.vtp`, in `vtk/`, where the
    /// index names it).
    pub fn particles(&self, rank: usize) -> String {
        format!("particles_{:04}_{rank}.vtp", self.frame)
    }
    /// Rank `rank`'s bond piece (`bonds_NNNN_R.vtp`, in `vtk/`).
    pub fn bonds(&self, rank: usize) -> String {
        format!("bonds_{:04}_{rank}.vtp", self.frame)
    }
    /// The particles' index of the pieces (`vtk/particles_NNNN.pvtp`).
    pub fn particles_index(&self) -> String {
        format!("vtk/particles_{:04}.pvtp", self.frame)
    }
    /// The bonds' index (`vtk/bonds_NNNN.pvtp`).
    pub fn bonds_index(&self) -> String {
        format!("vtk/bonds_{:04}.pvtp", self.frame)
    }
}

/// A frame's arrays over one [`FramePiece`].
struct FrameArrays {
    geometry: PieceGeometry,
    radius: Vec<f64>,
    disp: Vec<[f64; 3]>,
    vel: Vec<[f64; 3]>,
    broken_at: Vec<i32>,
    lines: Vec<[u32; 2]>,
    state: Vec<i32>,
}

impl FrameArrays {
    fn of(w: &World, piece: &FramePiece, with_ids: bool) -> Self {
        let s = w.state();
        let v3 = |v: crate::engine::state::Vec3| [v.x, v.y, v.z];
        let rows = &piece.rows;
        let mut state = vec![0i32; piece.bonds.len()];
        state.extend(piece.broken.iter().map(|b| match b.0 {
            FailureMode::Tension => 1,
            FailureMode::Shear => 2,
        }));
        FrameArrays {
            geometry: piece.geometry(w, with_ids),
            radius: rows.iter().map(|&k| w.model().radius[k]).collect(),
            disp: rows
                .iter()
                .map(|&k| v3(s.position[k] - s.initial_position[k]))
                .collect(),
            vel: rows.iter().map(|&k| v3(s.velocity[k])).collect(),
            broken_at: piece.broken_at.clone(),
            lines: piece.lines(),
            state,
        }
    }

    fn frame(&self) -> vtk::Frame<'_> {
        let g = &self.geometry;
        vtk::Frame {
            points: &g.points,
            ids: g.ids.as_deref(),
            particle_data: vec![
                DataArray::f64("radius", &self.radius),
                DataArray::vec3("displacement", &self.disp),
                DataArray::vec3("velocity", &self.vel),
                DataArray::i32("broken_bonds", &self.broken_at),
            ],
            bond_points: &g.bond_points,
            bond_point_ids: g.bond_point_ids.as_deref(),
            bonds: &self.lines,
            bond_data: vec![DataArray::i32("state", &self.state)],
        }
    }

    /// Writes the two files: a whole frame (`whole`, removing an earlier run's pieces
    /// of it, [`vtk::Frame::write_whole`]) or a rank's piece.
    fn write(&self, particles: &Path, bonds: &Path, whole: bool) -> Result<()> {
        let dir = particles.parent().unwrap_or(particles);
        let f = self.frame();
        let written = if whole {
            f.write_whole(particles, bonds)
        } else {
            f.write(particles, bonds)
        };
        written.map_err(io("writing a frame in", dir))
    }
}

/// Writes the `.pvtp` index files of the frame `at`, whose `ranks` pieces are written,
/// declaring the arrays of `piece` (of `w`), which every piece has.
pub fn write_piece_index(
    at: &FramePieces,
    ranks: usize,
    w: &World,
    piece: &FramePiece,
) -> Result<()> {
    let a = FrameArrays::of(w, piece, true);
    let names = |f: &dyn Fn(usize) -> String| -> Vec<String> { (0..ranks).map(f).collect() };
    a.frame()
        .write_index(
            &at.dir.join(at.particles_index()),
            &at.dir.join(at.bonds_index()),
            &names(&|r| at.particles(r)),
            &names(&|r| at.bonds(r)),
        )
        .map_err(io("writing a frame in", &at.dir))
}

/// Writes the summary, plots and crack pictures of a finished test.
pub fn write_final(dir: &Path, out: &Outcome) -> Result<()> {
    let p = dir.join("summary.json");
    write_json(&p, &out.summary).map_err(io("writing", &p))?;
    let rec = &out.records;
    let pts = |f: fn(&Record) -> (f64, f64)| rec.iter().map(f).collect::<Vec<_>>();
    let save = |name: &str, r: std::io::Result<[PathBuf; 2]>| {
        r.map(|_| ()).map_err(io("writing", &dir.join(name)))
    };
    // Each test's own names for the two axes of its curve.
    let loading = out.summary.test.as_ref().map(|t| t.loading);
    let (title, x_label, y_label) = match loading {
        Some(crate::lab::cylinder::Loading::Brazilian) => (
            "Brazilian test: splitting stress against the plates' approach",
            "δ / D [µε]",
            "σt = 2P / (π D t) [MPa]",
        ),
        Some(crate::lab::cylinder::Loading::Triaxial) => (
            "Triaxial test: deviator stress",
            "axial strain from the start of axial loading [µε]",
            "deviator q = σ1 − σ3 [MPa]",
        ),
        _ => ("Stress–strain", "axial strain [µε]", "stress [MPa]"),
    };
    let chart = LineChart::new(title, x_label, y_label)
        .with(Series::line(
            "top plate",
            pts(|r| (r.axial_strain * 1e6, r.stress_pa / 1e6)),
        ))
        .with(Series::line(
            "bottom plate",
            pts(|r| (r.axial_strain * 1e6, r.stress_bottom_pa / 1e6)),
        ));
    save("stress_strain", chart.save(dir.join("stress_strain")))?;
    let mut chart = LineChart::new("Volumetric strain", "axial strain [µε]", "strain [µε]")
        .with(Series::line(
            "volumetric (compaction +)",
            pts(|r| (r.axial_strain * 1e6, r.volumetric_strain * 1e6)),
        ))
        .with(Series::line(
            "radial, thesis gauge",
            pts(|r| (r.axial_strain * 1e6, r.radial_strain * 1e6)),
        ))
        .with(Series::line(
            "radial, surface fit",
            pts(|r| (r.axial_strain * 1e6, r.radial_strain_surface * 1e6)),
        ));
    chart.legend = LegendPos::UpperLeft;
    save(
        "volumetric_strain",
        chart.save(dir.join("volumetric_strain")),
    )?;
    let mut chart = LineChart::new("Broken bonds", "axial strain [µε]", "bonds broken")
        .with(Series::line(
            "tension",
            pts(|r| (r.axial_strain * 1e6, r.broken_tension as f64)),
        ))
        .with(Series::line(
            "shear",
            pts(|r| (r.axial_strain * 1e6, r.broken_shear as f64)),
        ));
    chart.legend = LegendPos::UpperLeft;
    save("broken_bonds", chart.save(dir.join("broken_bonds")))?;
    write_crack_pictures(dir, &out.end)
}

/// The mid-section pictures (thesis Figures 28–35) and the broken-bond pictures, from
/// what the end of the run read of the whole world (on the rank that writes).
pub fn write_crack_pictures(dir: &Path, end: &EndOfRun) -> Result<()> {
    let r_mean = end.mean_radius_m;
    let discs: Vec<Disc> = end
        .section
        .iter()
        .map(|p| Disc {
            x: p.x_m * 1e3,
            y: p.z_m * 1e3,
            r: p.radius_m * 1e3,
        })
        .collect();
    let save = |name: &str, r: std::io::Result<[PathBuf; 2]>| {
        r.map(|_| ()).map_err(io("writing", &dir.join(name)))
    };
    let axial: Vec<f64> = end.section.iter().map(|p| p.dz_m * 1e3).collect();
    let pic = SectionPicture::new(
        "Mid-section: axial displacement",
        discs.clone(),
        axial,
        Colormap::Viridis,
        "axial displacement [mm], 1st–99th percentile",
    )
    .labels("x [mm]", "z [mm]");
    save(
        "section_axial_displacement",
        pic.save(dir.join("section_axial_displacement")),
    )?;
    let lateral: Vec<f64> = end.section.iter().map(|p| p.dx_m * 1e3).collect();
    let pic = SectionPicture::new(
        "Mid-section: lateral (x) displacement",
        discs.clone(),
        lateral,
        Colormap::Diverging,
        "lateral displacement [mm], 1st–99th percentile",
    )
    .labels("x [mm]", "z [mm]");
    save(
        "section_lateral_displacement",
        pic.save(dir.join("section_lateral_displacement")),
    )?;
    let seg = |(f, [a, b]): (&crate::engine::bond::BondFailure, &[Vec3; 2])| Segment {
        a: (a.x * 1e3, a.z * 1e3),
        b: (b.x * 1e3, b.z * 1e3),
        category: match f.mode {
            FailureMode::Tension => 0,
            FailureMode::Shear => 1,
        },
    };
    let broken = || end.broken.iter().zip(&end.broken_ends_m);
    let in_slab: Vec<Segment> = broken()
        .filter(|(f, _)| f.position[1].abs() < 2.0 * r_mean)
        .map(seg)
        .collect();
    let pic = BondPicture::new("Broken bonds, mid-slab |y| < 2 r", discs.clone(), in_slab)
        .labels("x [mm]", "z [mm]");
    save(
        "broken_bonds_section",
        pic.save(dir.join("broken_bonds_section")),
    )?;
    let all: Vec<Segment> = broken().map(seg).collect();
    let pic = BondPicture::new("Broken bonds, all, projected on x–z", discs, all)
        .labels("x [mm]", "z [mm]");
    save(
        "broken_bonds_projection",
        pic.save(dir.join("broken_bonds_projection")),
    )
}
