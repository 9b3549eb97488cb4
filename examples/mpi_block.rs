//! The split-world test's bonded block on MPI ranks (feature `mpi`), for tests/mpi.rs:
//!
//! `mpirun -np N mpi_block STEPS BITS_OUT [--resume CHECKPOINT] [--checkpoint-out PATH]`
//!
//! runs the block (or the world of CHECKPOINT, each rank reading its share of it)
//! split over the ranks for STEPS steps,
//! gathers it on rank 0 and writes every bit a step depends on to BITS_OUT (one
//! hexadecimal u64 per line), and if asked a checkpoint to PATH, every rank writing
//! its own part (`DistWorld::save_checkpoint`).

#[cfg(feature = "mpi")]
#[path = "../tests/common/block.rs"]
mod common;

#[cfg(feature = "mpi")]
fn main() {
    use dembond::dist::{Comm, DistWorld};
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: mpi_block STEPS BITS_OUT [--resume CHECKPOINT] [--checkpoint-out PATH]";
    let steps: u64 = args.get(1).and_then(|s| s.parse().ok()).expect(usage);
    let out = args.get(2).expect(usage).clone();
    let opt = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .map(|k| args.get(k + 1).expect(usage).clone())
    };
    let comm = dembond::dist::mpi::MpiComm::init().unwrap();
    let ranks = comm.size();
    let opts = common::split_options();
    // A checkpoint is read by each rank's share (`dist::load_split`).
    let mut d = match opt("--resume") {
        Some(path) => dembond::dist::load_split(path, comm, opts).unwrap(),
        None => DistWorld::new(common::block(), comm, opts).unwrap(),
    };
    d.run(steps).unwrap();
    if let Some(path) = opt("--checkpoint-out") {
        let kind = dembond::engine::checkpoint::KIND_WORLD;
        d.save_checkpoint(path.as_ref(), kind, &[]).unwrap();
    }
    let (failures, across) = d.failure_counts();
    let redistributions = d.redistributions();
    let loads = d.balance();
    if let Some(w) = d.gather().unwrap() {
        let text: String = common::bits(&w)
            .iter()
            .map(|b| format!("{b:016x}\n"))
            .collect();
        std::fs::write(&out, text).unwrap();
        let owned: Vec<usize> = loads.iter().map(|l| l.owned).collect();
        println!(
            "{ranks} ranks: {failures} failures ({across} across ranks), {redistributions} redistributions, owned {owned:?}"
        );
    }
}

#[cfg(not(feature = "mpi"))]
fn main() {
    eprintln!(
        "mpi_block needs the mpi feature: cargo build --release --features mpi --example mpi_block"
    );
    std::process::exit(2);
}
