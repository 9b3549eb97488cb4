//! Overlays the stress–strain curves of several cylinder runs on one plot.
//!
//! `cargo run --release --example overlay_curves -- OUT_STEM LABEL=DIR [LABEL=DIR ...]`
//! reads `DIR/stress_strain.csv` of each run and writes `OUT_STEM.png` and `.svg`.

use dembond::io::csv::read_records;
use dembond::io::plot::{LineChart, Series};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some((stem, runs)) = args.split_first() else {
        eprintln!("usage: overlay_curves OUT_STEM LABEL=DIR ...");
        std::process::exit(2);
    };
    let mut chart = LineChart::new(
        "Stress–strain, cylinder 80 × 25 mm",
        "axial strain [µε]",
        "stress [MPa]",
    );
    for run in runs {
        let (label, dir) = run.rsplit_once('=').unwrap_or((run, run));
        let (header, rows) =
            read_records(format!("{dir}/stress_strain.csv")).expect("stress_strain.csv");
        let ce = header.iter().position(|h| h == "axial_strain").unwrap();
        let cs = header.iter().position(|h| h == "stress_pa").unwrap();
        let pts = rows.iter().map(|r| (r[ce] * 1e6, r[cs] / 1e6)).collect();
        chart = chart.with(Series::line(label, pts));
    }
    chart.save(stem).expect("writing the plot");
}
