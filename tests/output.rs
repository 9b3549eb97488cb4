//! Output layer: files that survive a kill, VTK files that read back, figures that
//! render. Set `DEMBOND_PLOT_DIR=/some/dir` to keep one example of each figure there.

use std::collections::HashMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use dembond::io::csv::{CsvLog, read_records};
use dembond::io::plot::{
    BondPicture, Colormap, Disc, LineChart, Rgb, SectionPicture, Segment, Series, pareto_front,
};
use dembond::io::vtk::{self, DataArray, Encoding, PvdCollection};
use dembond::io::{AtomicFile, write_atomic, write_json};

// ---------------------------------------------------------------------------------
// CSV
// ---------------------------------------------------------------------------------

const HEADER: [&str; 4] = ["step", "strain", "stress_pa", "broken_bonds"];

fn record(i: u64) -> [f64; 4] {
    let s = i as f64 * 1.0e-6 / 3.0;
    [i as f64, s, 3.0e10 * s * (1.0 - s), (i / 7) as f64]
}

fn check_consecutive(records: &[Vec<f64>]) {
    for (i, r) in records.iter().enumerate() {
        let want = record(i as u64);
        assert_eq!(r.len(), 4, "record {i}");
        for (a, b) in r.iter().zip(want) {
            assert_eq!(a.to_bits(), b.to_bits(), "record {i}: {r:?} vs {want:?}");
        }
    }
}

/// Run as a child process by `csv_log_survives_sigkill`: writes records until killed.
#[test]
#[ignore = "helper: run as a child process by csv_log_survives_sigkill"]
fn csv_child_writer() {
    let Ok(path) = std::env::var("DEMBOND_CSV_CHILD") else {
        return;
    };
    let mut log = CsvLog::create(&path, &HEADER).unwrap().with_batch_size(7);
    for i in 0.. {
        log.append(&record(i)).unwrap();
    }
}

#[test]
fn csv_log_survives_sigkill() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("log.csv");
    for round in 0..3 {
        let _ = fs::remove_file(&path); // so the size polled below is this round's
        let mut child = Command::new(std::env::current_exe().unwrap())
            .args([
                "--ignored",
                "--exact",
                &this_test!("csv_child_writer"),
                "--nocapture",
            ])
            .env("DEMBOND_CSV_CHILD", &path)
            .stdout(std::process::Stdio::null())
            .spawn()
            .unwrap();
        // Let it write a varying amount, then kill it (SIGKILL on unix).
        let want = 2_000 + 5_000 * round as u64;
        let t0 = Instant::now();
        loop {
            let len = fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
            if len > want * 30 || t0.elapsed() > Duration::from_secs(20) {
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        child.kill().unwrap();
        let status = child.wait().unwrap();
        assert!(!status.success(), "the child was killed, not finished");

        let (header, records) = read_records(&path).unwrap();
        assert_eq!(header, HEADER);
        assert!(records.len() > 100, "only {} records", records.len());
        check_consecutive(&records);
        let text = fs::read_to_string(&path).unwrap();
        if text.ends_with('\n') {
            assert_eq!(records.len() % 7, 0, "whole batches only");
        } else {
            // A kill inside the write system call of a batch that crosses a page
            // boundary can cut that one write short (Linux checks for a fatal signal
            // between pages; seen about once in 100 kills here). What is there must
            // then be the start of that batch, and reopening cuts the torn line off.
            let batch_start = records.len() / 7 * 7;
            let at = text
                .match_indices('\n')
                .nth(batch_start)
                .map_or(0, |(i, _)| i + 1);
            let batch: String = (batch_start as u64..batch_start as u64 + 7)
                .map(|i| {
                    let r = record(i);
                    format!("{},{},{},{}\n", r[0], r[1], r[2], r[3])
                })
                .collect();
            assert!(batch.starts_with(&text[at..]), "torn tail is not ours");
            let log = CsvLog::reopen_complete(&path, &HEADER).unwrap();
            assert_eq!(log.records(), records.len() as u64);
        }
        assert!(fs::read_to_string(&path).unwrap().ends_with('\n'));
    }

    // Resume from a "checkpoint" at 100 records.
    let mut log = CsvLog::reopen_truncated(&path, &HEADER, 100).unwrap();
    assert_eq!(log.records(), 100);
    for i in 100..110 {
        log.append(&record(i)).unwrap();
    }
    drop(log);
    let (_, records) = read_records(&path).unwrap();
    assert_eq!(records.len(), 110);
    check_consecutive(&records);
}

#[test]
fn csv_log_forgotten_mid_batch_keeps_whole_batches() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("log.csv");
    let mut log = CsvLog::create(&path, &HEADER).unwrap().with_batch_size(10);
    for i in 0..25 {
        log.append(&record(i)).unwrap();
    }
    assert_eq!(log.pending(), 5);
    std::mem::forget(log); // as if killed: no Drop, no flush
    let text = fs::read_to_string(&path).unwrap();
    assert!(text.ends_with('\n'));
    let (_, records) = read_records(&path).unwrap();
    assert_eq!(records.len(), 20);
    check_consecutive(&records);

    // Dropping (the normal way) flushes the partial batch.
    let mut log = CsvLog::reopen_complete(&path, &HEADER)
        .unwrap()
        .with_batch_size(10);
    assert_eq!(log.records(), 20);
    for i in 20..23 {
        log.append(&record(i)).unwrap();
    }
    drop(log);
    assert_eq!(read_records(&path).unwrap().1.len(), 23);
}

#[test]
fn csv_reopen_cuts_a_torn_tail_and_keeps_exactly_n() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("log.csv");
    {
        let mut log = CsvLog::create(&path, &HEADER).unwrap();
        for i in 0..50 {
            log.append(&record(i)).unwrap();
        }
    }
    // A torn last line, as a kill inside a write system call could leave.
    let mut bytes = fs::read(&path).unwrap();
    bytes.extend_from_slice(b"50,1.6666");
    fs::write(&path, &bytes).unwrap();
    assert_eq!(
        read_records(&path).unwrap().1.len(),
        50,
        "reader skips torn tail"
    );

    let log = CsvLog::reopen_complete(&path, &HEADER).unwrap();
    assert_eq!(log.records(), 50);
    drop(log);
    assert!(fs::read_to_string(&path).unwrap().ends_with('\n'));

    let log = CsvLog::reopen_truncated(&path, &HEADER, 17).unwrap();
    assert_eq!(log.records(), 17);
    drop(log);
    let (_, records) = read_records(&path).unwrap();
    assert_eq!(records.len(), 17);
    check_consecutive(&records);

    // Asking for more than there is, or with another header, fails and changes nothing.
    assert!(CsvLog::reopen_truncated(&path, &HEADER, 18).is_err());
    assert!(CsvLog::reopen_truncated(&path, &["step", "strain"], 5).is_err());
    assert_eq!(read_records(&path).unwrap().1.len(), 17);
}

// ---------------------------------------------------------------------------------
// Atomic files and JSON
// ---------------------------------------------------------------------------------

fn temp_leftovers(dir: &Path) -> Vec<String> {
    fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp."))
        .collect()
}

#[test]
fn atomic_write_replaces_and_cleans_up() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("checkpoint.bin");
    write_atomic(&p, &[1u8; 10_000]).unwrap();
    write_atomic(&p, b"short").unwrap();
    assert_eq!(fs::read(&p).unwrap(), b"short");
    {
        use std::io::Write;
        let mut f = AtomicFile::create(&p).unwrap();
        f.write_all(b"never committed").unwrap();
    }
    assert_eq!(fs::read(&p).unwrap(), b"short");
    assert!(temp_leftovers(dir.path()).is_empty());

    #[derive(serde::Serialize)]
    struct Summary {
        peak_stress_pa: f64,
        strain_at_peak: f64,
        broken_bonds: u64,
    }
    let j = dir.path().join("summary.json");
    write_json(
        &j,
        &Summary {
            peak_stress_pa: 3.81e7,
            strain_at_peak: 2.1e-3,
            broken_bonds: 1234,
        },
    )
    .unwrap();
    let v: serde_json::Value = serde_json::from_str(&fs::read_to_string(&j).unwrap()).unwrap();
    assert_eq!(v["broken_bonds"], 1234);
    assert!(temp_leftovers(dir.path()).is_empty());
}

// ---------------------------------------------------------------------------------
// VTK: a tiny DOM over quick-xml, then read the arrays back
// ---------------------------------------------------------------------------------

#[derive(Debug, Default)]
struct Node {
    name: String,
    attrs: HashMap<String, String>,
    text: String,
    children: Vec<Node>,
}

impl Node {
    fn find_all<'a>(&'a self, name: &str, out: &mut Vec<&'a Node>) {
        if self.name == name {
            out.push(self);
        }
        self.children.iter().for_each(|c| c.find_all(name, out));
    }
    fn all(&self, name: &str) -> Vec<&Node> {
        let mut v = Vec::new();
        self.find_all(name, &mut v);
        v
    }
    fn one(&self, name: &str) -> &Node {
        let v = self.all(name);
        assert_eq!(v.len(), 1, "one <{name}>");
        v[0]
    }
    fn attr(&self, k: &str) -> &str {
        self.attrs
            .get(k)
            .unwrap_or_else(|| panic!("<{}> has no {k}", self.name))
    }
}

fn parse_xml(text: &str) -> Node {
    use quick_xml::events::{BytesStart, Event};
    let mut reader = quick_xml::Reader::from_str(text);
    let node = |e: &BytesStart| Node {
        name: e.name().as_ref().to_owned(),
        attrs: e
            .attributes()
            .map(|a| {
                let a = a.unwrap();
                let v = a.value.to_string();
                let v = v
                    .replace("&lt;", "<")
                    .replace("&gt;", ">")
                    .replace("&quot;", "\"")
                    .replace("&apos;", "'")
                    .replace("&amp;", "&");
                (a.key.as_ref().to_owned(), v)
            })
            .collect(),
        ..Default::default()
    };
    let mut stack = vec![Node::default()];
    loop {
        match reader.read_event().expect("well-formed XML") {
            Event::Start(e) => stack.push(node(&e)),
            Event::Empty(e) => stack.last_mut().unwrap().children.push(node(&e)),
            Event::Text(t) => stack.last_mut().unwrap().text.push_str(&t),
            Event::End(_) => {
                let n = stack.pop().unwrap();
                stack.last_mut().expect("balanced tags").children.push(n);
            }
            Event::Eof => break,
            _ => {}
        }
    }
    assert_eq!(stack.len(), 1, "every tag closed");
    let mut doc = stack.pop().unwrap();
    assert_eq!(doc.children.len(), 1, "one root element");
    doc.children.pop().unwrap()
}

fn b64_decode(s: &str) -> Vec<u8> {
    let val = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => panic!("bad base64 byte {c}"),
    };
    let clean: Vec<u8> = s.bytes().filter(|c| !c.is_ascii_whitespace()).collect();
    assert_eq!(clean.len() % 4, 0);
    let mut out = Vec::new();
    for q in clean.chunks(4) {
        let pad = q.iter().filter(|&&c| c == b'=').count();
        let n = q
            .iter()
            .map(|&c| if c == b'=' { 0 } else { val(c) as u32 })
            .fold(0u32, |acc, v| (acc << 6) | v);
        let b = [(n >> 16) as u8, (n >> 8) as u8, n as u8];
        out.extend_from_slice(&b[..3 - pad]);
    }
    out
}

/// The array's values as f64 (Int types converted), checking the binary header.
fn values(a: &Node) -> Vec<f64> {
    let ty = a.attr("type");
    match a.attr("format") {
        "ascii" => a
            .text
            .split_whitespace()
            .map(|t| t.parse::<f64>().unwrap())
            .collect(),
        "binary" => {
            let bytes = b64_decode(&a.text);
            let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
            let data = &bytes[8..];
            assert_eq!(n, data.len(), "UInt64 header gives the byte count");
            match ty {
                "Float64" => data
                    .chunks(8)
                    .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
                    .collect(),
                "Int64" => data
                    .chunks(8)
                    .map(|c| i64::from_le_bytes(c.try_into().unwrap()) as f64)
                    .collect(),
                "Int32" => data
                    .chunks(4)
                    .map(|c| i32::from_le_bytes(c.try_into().unwrap()) as f64)
                    .collect(),
                t => panic!("unexpected type {t}"),
            }
        }
        f => panic!("unexpected format {f}"),
    }
}

fn named<'a>(section: &'a Node, name: &str) -> &'a Node {
    section
        .all("DataArray")
        .into_iter()
        .find(|a| a.attrs.get("Name").map(String::as_str) == Some(name))
        .unwrap_or_else(|| panic!("no array {name}"))
}

fn same_bits(a: &[f64], b: &[f64]) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert!(x.to_bits() == y.to_bits() || (x == y), "{x} vs {y}");
    }
}

#[test]
fn vtk_particles_and_bonds_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let pts: Vec<[f64; 3]> = (0..5)
        .map(|i| [i as f64 * 0.01, 0.1 / 3.0, -(i as f64) * 1e-9])
        .collect();
    let radius = [1e-3, 2e-3, 1.5e-3, 0.7e-3, 1.0 / 3.0 * 1e-3];
    let broken = [0, 3, 1, 0, -2];
    let vel: Vec<[f64; 3]> = (0..5).map(|i| [i as f64, -0.5, 1e-300]).collect();

    for enc in [Encoding::Base64, Encoding::Ascii] {
        let p = dir.path().join(format!("particles_{enc:?}.vtp"));
        let mut radius_with_nan = radius;
        if enc == Encoding::Base64 {
            radius_with_nan[4] = f64::NAN; // exact in binary, including NaN
        }
        vtk::write_particles(
            &p,
            &pts,
            &[
                DataArray::f64("radius", &radius_with_nan),
                DataArray::i32("broken_bond_count", &broken),
                DataArray::vec3("velocity", &vel),
            ],
            enc,
        )
        .unwrap();
        let doc = parse_xml(&fs::read_to_string(&p).unwrap());
        assert_eq!(doc.name, "VTKFile");
        assert_eq!(doc.attr("type"), "PolyData");
        let piece = doc.one("Piece");
        assert_eq!(piece.attr("NumberOfPoints"), "5");
        assert_eq!(piece.attr("NumberOfVerts"), "5");
        let pd = doc.one("PointData");
        assert_eq!(pd.all("DataArray").len(), 3);
        let r = values(named(pd, "radius"));
        if enc == Encoding::Base64 {
            assert!(r[4].is_nan());
            same_bits(&r[..4], &radius[..4]);
        } else {
            same_bits(&r, &radius);
        }
        same_bits(
            &values(named(pd, "broken_bond_count")),
            &broken.map(f64::from),
        );
        let v = named(pd, "velocity");
        assert_eq!(v.attr("NumberOfComponents"), "3");
        same_bits(&values(v), vel.as_flattened());
        let points = doc.one("Points").one("DataArray");
        same_bits(&values(points), pts.as_flattened());
        let verts = doc.one("Verts");
        same_bits(&values(named(verts, "connectivity")), &[0., 1., 2., 3., 4.]);
        same_bits(&values(named(verts, "offsets")), &[1., 2., 3., 4., 5.]);
    }

    let b = dir.path().join("bonds.vtp");
    let bonds = [[0u32, 1], [1, 2], [3, 4]];
    let state = [0, 1, 2];
    let force = [1.5e3, 0.0, -2.0e2];
    vtk::write_bonds(
        &b,
        &pts,
        &bonds,
        &[DataArray::f64("radius", &radius)],
        &[
            DataArray::i32("state", &state),
            DataArray::f64("normal_force_n", &force),
        ],
        Encoding::Base64,
    )
    .unwrap();
    let doc = parse_xml(&fs::read_to_string(&b).unwrap());
    let piece = doc.one("Piece");
    assert_eq!(piece.attr("NumberOfPoints"), "5");
    assert_eq!(piece.attr("NumberOfLines"), "3");
    assert_eq!(piece.attr("NumberOfVerts"), "0");
    let lines = doc.one("Lines");
    same_bits(
        &values(named(lines, "connectivity")),
        &[0., 1., 1., 2., 3., 4.],
    );
    same_bits(&values(named(lines, "offsets")), &[2., 4., 6.]);
    let cd = doc.one("CellData");
    same_bits(&values(named(cd, "state")), &[0., 1., 2.]);
    same_bits(&values(named(cd, "normal_force_n")), &force);
    assert!(temp_leftovers(dir.path()).is_empty());
}

#[test]
fn pvd_is_valid_after_every_frame() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    fs::create_dir(&frames).unwrap();
    let pvd = dir.path().join("particles.pvd");
    let mut c = PvdCollection::create(&pvd).unwrap();
    let check = |n: usize| {
        let doc = parse_xml(&fs::read_to_string(&pvd).unwrap());
        assert_eq!(doc.attr("type"), "Collection");
        let sets = doc.one("Collection").all("DataSet");
        assert_eq!(sets.len(), n);
        for (k, s) in sets.iter().enumerate() {
            assert_eq!(s.attr("file"), format!("frames/p_{k:04}.vtp"));
            assert_eq!(
                s.attr("timestep").parse::<f64>().unwrap(),
                k as f64 * 2.5e-6
            );
            // The file it names exists and is complete, relative to the pvd.
            assert!(dir.path().join(s.attr("file")).exists());
        }
    };
    check(0);
    let pts = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
    for k in 0..4 {
        let f = frames.join(format!("p_{k:04}.vtp"));
        vtk::write_particles(&f, &pts, &[], Encoding::Base64).unwrap();
        c.push(k as f64 * 2.5e-6, &f).unwrap();
        check(k + 1);
    }
    // Resume from a checkpoint at t = 5e-6: frames 0..=2 stay.
    let mut c = PvdCollection::load(&pvd).unwrap();
    assert_eq!(c.entries().len(), 4);
    c.retain_until(5e-6).unwrap();
    check(3);
    assert!(temp_leftovers(dir.path()).is_empty());
}

// ---------------------------------------------------------------------------------
// Figures
// ---------------------------------------------------------------------------------

fn plot_dir() -> (Option<tempfile::TempDir>, PathBuf) {
    match std::env::var_os("DEMBOND_PLOT_DIR") {
        Some(d) => {
            fs::create_dir_all(&d).unwrap();
            (None, PathBuf::from(d))
        }
        None => {
            let t = tempfile::tempdir().unwrap();
            let p = t.path().to_path_buf();
            (Some(t), p)
        }
    }
}

/// Decodes a PNG and checks its size and that it is not one flat colour.
fn check_png(path: &Path, size: (u32, u32)) {
    let decoder = png::Decoder::new(std::io::BufReader::new(fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), size);
    let px = &buf[..info.buffer_size()];
    let white = px.chunks(3).filter(|c| c == &[255, 255, 255]).count();
    let total = px.len() / 3;
    assert!(white < total * 99 / 100, "{}: almost blank", path.display());
    let distinct: std::collections::HashSet<&[u8]> = px.chunks(3).collect();
    assert!(
        distinct.len() > 20,
        "{}: {} colours",
        path.display(),
        distinct.len()
    );
}

fn check_svg(path: &Path, texts: &[&str]) {
    let s = fs::read_to_string(path).unwrap();
    assert!(s.starts_with("<svg") || s.starts_with("<?xml"));
    assert!(s.trim_end().ends_with("</svg>"));
    for t in texts {
        assert!(s.contains(t), "{}: no text {t:?}", path.display());
    }
}

/// A synthetic concrete-like stress–strain curve (MPa against ‰).
fn curve(peak: f64, eps0: f64) -> Vec<(f64, f64)> {
    (0..=120)
        .map(|i| {
            let e = i as f64 * 0.03;
            let x = e / eps0;
            (e, peak * 2.0 * x / (1.0 + x * x))
        })
        .collect()
}

#[test]
fn line_chart_png_and_svg() {
    let (_keep, dir) = plot_dir();
    let chart = LineChart::new(
        "Uniaxial compression: stress–strain",
        "Axial strain [‰]",
        "Axial stress [MPa]",
    )
    .with(Series::line("DEM, 10 000 particles", curve(38.0, 2.1)))
    .with(Series::line("DEM, 40 000 particles", curve(36.5, 2.2)))
    .with(Series::scatter(
        "experiment",
        curve(37.0, 2.15).into_iter().step_by(10).collect(),
    ));
    let [png, svg] = chart.save(dir.join("stress_strain")).unwrap();
    check_png(&png, chart.size);
    check_svg(
        &svg,
        &["stress–strain", "Axial strain [‰]", "DEM, 40 000 particles"],
    );

    // Error against wall time, log–log, with the Pareto front highlighted.
    let runs: Vec<(f64, f64)> = (0..40)
        .map(|i| {
            let t = 2f64.powf(i as f64 * 0.3);
            let e = 0.5 / t.sqrt() * (1.0 + 0.8 * ((i * 7919) % 13) as f64 / 13.0);
            (t, e)
        })
        .collect();
    let front = pareto_front(&runs);
    assert!(front.len() >= 2 && front.len() < runs.len());
    let mut chart = LineChart::new(
        "Accuracy against cost",
        "Wall time [s]",
        "Relative error of peak stress [-]",
    )
    .with(Series::scatter("runs", runs))
    .with(Series::line_points("Pareto front", front).color(Rgb::RED))
    .log_axes(true, true);
    chart.size = (900, 650);
    let [png, svg] = chart.save(dir.join("pareto")).unwrap();
    check_png(&png, (900, 650));
    check_svg(&svg, &["Accuracy against cost", "Pareto front"]);
}

/// A mid-section of a cylinder (x across, z up; mm), discs on a jittered grid.
fn section_discs() -> Vec<Disc> {
    let mut v = Vec::new();
    let mut k = 0u32;
    let mut z = 3.0;
    while z < 300.0 {
        let mut x = -72.0;
        while x < 72.0 {
            k = k.wrapping_mul(1_103_515_245).wrapping_add(12_345);
            let r = 1.5 + 1.3 * ((k >> 16) % 100) as f64 / 100.0;
            v.push(Disc { x, y: z, r });
            x += 6.2;
        }
        z += 6.2;
    }
    v
}

#[test]
fn section_pictures_png_and_svg() {
    let (_keep, dir) = plot_dir();
    let discs = section_discs();
    let axial: Vec<f64> = discs.iter().map(|d| -0.6 * d.y / 300.0).collect();
    let pic = SectionPicture::new(
        "Mid-section: axial displacement",
        discs.clone(),
        axial,
        Colormap::Viridis,
        "Axial displacement [mm]",
    )
    .labels("x [mm]", "z [mm]");
    let [png, svg] = pic.save(dir.join("section_axial")).unwrap();
    check_png(&png, pic.size);
    check_svg(
        &svg,
        &["Mid-section: axial displacement", "Axial displacement [mm]"],
    );

    let lateral: Vec<f64> = discs
        .iter()
        .map(|d| 0.04 * d.x / 75.0 * (1.0 - ((d.y - 150.0) / 150.0).powi(2)))
        .collect();
    let pic = SectionPicture::new(
        "Mid-section: lateral displacement",
        discs,
        lateral,
        Colormap::Diverging,
        "Lateral displacement [mm]",
    )
    .labels("x [mm]", "z [mm]");
    let [png, svg] = pic.save(dir.join("section_lateral")).unwrap();
    check_png(&png, pic.size);
    check_svg(&svg, &["Lateral displacement [mm]"]);

    // Values and discs must match.
    let bad = SectionPicture::new(
        "x",
        vec![Disc {
            x: 0.,
            y: 0.,
            r: 1.,
        }],
        vec![],
        Colormap::Viridis,
        "v",
    );
    assert!(bad.save_png(dir.join("bad.png")).is_err());
    assert!(!dir.join("bad.png").exists());
}

#[test]
fn bond_picture_png_and_svg() {
    let (_keep, dir) = plot_dir();
    let discs = section_discs();
    // Bonds between grid neighbours; two diagonal crack bands break them.
    let mut segments = Vec::new();
    for (i, a) in discs.iter().enumerate() {
        for b in &discs[i + 1..] {
            let d = ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt();
            if d > 6.5 {
                continue;
            }
            let (mx, mz) = ((a.x + b.x) / 2.0, (a.y + b.y) / 2.0);
            let band1 = (mz - 150.0 - 1.6 * mx).abs() < 8.0;
            let band2 = (mz - 150.0 + 1.6 * mx).abs() < 5.0;
            let category = if band1 {
                0
            } else if band2 {
                1
            } else {
                continue;
            };
            segments.push(Segment {
                a: (a.x, a.y),
                b: (b.x, b.y),
                category,
            });
        }
    }
    let n_tension = segments.iter().filter(|s| s.category == 0).count();
    let pic = BondPicture::new("Broken bonds at 80 % post-peak", discs, segments)
        .labels("x [mm]", "z [mm]");
    let [png, svg] = pic.save(dir.join("broken_bonds")).unwrap();
    check_png(&png, pic.size);
    check_svg(
        &svg,
        &[
            "Broken bonds at 80 % post-peak",
            &format!("broken in tension ({n_tension})"),
            "broken in shear",
        ],
    );
}
