//! `mpirun -np N cargo run --release --features mpi --example mpi_exchange`: each rank
//! hands each rank a buffer naming both and the round; each checks what it got.
#[cfg(feature = "mpi")]
fn main() {
    // As the CLI does: on a worker of a rayon pool.
    rayon::ThreadPoolBuilder::new().build().unwrap().install(run);
}

#[cfg(feature = "mpi")]
fn run() {
    use dembond::dist::Comm;
    let mut c = dembond::dist::mpi::MpiComm::init().unwrap();
    let (me, n) = (c.rank(), c.size());
    for round in 0..100usize {
        let send = (0..n)
            .map(|to| vec![me as u8, to as u8, round as u8].repeat((me + to + round) % 5))
            .collect();
        let got = c.exchange(send);
        for (from, b) in got.iter().enumerate() {
            let want = vec![from as u8, me as u8, round as u8].repeat((me + from + round) % 5);
            assert_eq!(b, &want, "rank {me} from {from} round {round}");
        }
    }
    println!("rank {me} of {n}: 100 exchanges checked");
}
#[cfg(not(feature = "mpi"))]
fn main() {
    eprintln!("build with --features mpi");
}
