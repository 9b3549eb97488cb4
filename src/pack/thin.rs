//! Lowering the density of a constructive packing to a target by removing spheres.
//!
//! Removing a sphere never moves the others, so every remaining contact (gap ≈ 0) is
//! kept exactly: the network only loses the contacts of the removed spheres. Removal is
//! in a seeded random order, but a sphere is skipped while removing it would leave one
//! of its neighbours with fewer than `floor` contacts; `floor` starts at 3 (a sphere
//! resting on three others) and is lowered to 2, 1, 0 only when the target cannot be
//! reached otherwise. The mean coordination falls roughly in proportion,
//! Z_thinned ≈ Z_full (1 − 2 f) for a removed fraction f of the spheres (each removed
//! sphere takes its Z contacts away from the N Z / 2 pairs), measured in docs/packing.md.

use rand::RngExt;

use super::report::close_pairs;
use super::{Domain, Method, PackError, Packing};

pub(crate) fn thin_to_density<R: rand::Rng + ?Sized>(
    p: Packing,
    domain: &Domain,
    target: f64,
    bond_gap_m: f64,
    rng: &mut R,
) -> Result<Packing, PackError> {
    let vol = domain.volume_m3();
    let v = |r: f64| 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
    let mut solid: f64 = p.radii.iter().map(|&r| v(r)).sum();
    let reached = solid / vol;
    if reached < target - 0.005 {
        return Err(PackError::TargetUnreachable {
            method: Method::Constructive,
            target,
            reached,
        });
    }
    let n = p.len();
    let pairs = close_pairs(&p, bond_gap_m);
    // Adjacency (CSR).
    let mut deg = vec![0u32; n];
    for &(i, j, _) in &pairs {
        deg[i as usize] += 1;
        deg[j as usize] += 1;
    }
    let mut start = vec![0usize; n + 1];
    for i in 0..n {
        start[i + 1] = start[i] + deg[i] as usize;
    }
    let mut fill = start.clone();
    let mut adj = vec![0u32; start[n]];
    for &(i, j, _) in &pairs {
        adj[fill[i as usize]] = j;
        fill[i as usize] += 1;
        adj[fill[j as usize]] = i;
        fill[j as usize] += 1;
    }
    // Seeded Fisher–Yates order.
    let mut order: Vec<u32> = (0..n as u32).collect();
    for i in (1..n).rev() {
        let j = rng.random_range(0..=i);
        order.swap(i, j);
    }
    let mut alive = vec![true; n];
    // Remove while that brings the density closer to the target.
    let wants = |solid: f64, r: f64| (solid - v(r)) / vol >= target - 0.5 * v(r) / vol;
    'floors: for floor in [3u32, 2, 1, 0] {
        for &i in &order {
            let iu = i as usize;
            if !alive[iu] {
                continue;
            }
            if solid / vol <= target {
                break 'floors;
            }
            if !wants(solid, p.radii[iu]) {
                continue;
            }
            let nbrs = &adj[start[iu]..start[iu + 1]];
            if nbrs
                .iter()
                .any(|&j| alive[j as usize] && deg[j as usize] <= floor)
            {
                continue;
            }
            alive[iu] = false;
            solid -= v(p.radii[iu]);
            for &j in nbrs {
                deg[j as usize] -= 1;
            }
        }
    }
    let mut out = Packing::default();
    for ((c, r), a) in p.centers.iter().zip(&p.radii).zip(&alive) {
        if *a {
            out.centers.push(*c);
            out.radii.push(*r);
        }
    }
    Ok(out)
}
