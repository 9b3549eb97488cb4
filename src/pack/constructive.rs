//! Constructive packing: a geometric advancing front with the global "lowest position"
//! criterion.
//!
//! Every new sphere is put where it touches three objects — three spheres, two spheres
//! and a wall, or one sphere and two walls — without overlapping any other, and of all
//! such positions the one nearest the floor (smallest z) is taken. The positions are the
//! closed-form intersections of [`super::geom`] (Feng, Han & Owen 2003, "An advancing
//! front packing of polygons, ellipses and spheres"); the lowest-first rule is the
//! "global criterion" of sequential deposition (Tory, Church, Tam & Ratner 1973; Jodrey
//! & Tory 1979), which gives random packings of about 0.60 in bulk, slightly denser than
//! the drop-and-roll algorithm of Visscher & Bolsterli (1972, 0.58).
//!
//! The front is a priority queue of candidate positions. When a sphere is placed, the
//! candidates that touch it are computed from the spheres and walls near it (found in a
//! uniform grid, so each placement costs O(1) and the packing O(N log N) with a small
//! log term from the queue); candidates that later become overlapped are dropped when
//! they reach the head of the queue. The packing ends when the queue is empty: no free
//! position touching three objects is left, i.e. the domain is full.
//!
//! The floor is first seeded by random sequential addition at 2D coverage
//! [`SEED_COVERAGE`] (for a cylinder the first seed touches the side wall): a perfectly
//! flat start would make the lowest-first rule grow a crystal (every pocket of a
//! triangular layer is a lattice site); random seeds make the first layer, and with it
//! the whole packing, disordered.
//!
//! Poly-disperse sizes: radii are drawn into a small look-ahead buffer; a candidate is
//! computed for the smallest buffered radius and, when it reaches the head of the queue,
//! re-solved for each buffered radius in draw order; the first that fits is placed (so
//! large spheres do not block the front). Every drawn radius is eventually placed except
//! the at most [`BUFFER`] left in the buffer at the end, so the sizes follow the
//! requested distribution.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, VecDeque};

use rand::RngExt;

use super::domain::{Domain, Wall};
use super::geom::{self, V3, dist2};
use super::grid::{DynGrid, GridGeom};
use super::{Packing, SizeDistribution};

/// 2D coverage of the random seeds on the floor (fraction of the floor area).
pub(crate) const SEED_COVERAGE: f64 = 0.2;
/// Look-ahead buffer of drawn radii for poly-disperse packings.
pub(crate) const BUFFER: usize = 16;
/// Relative tolerance of the overlap and containment checks (× radius).
const TOL: f64 = 1e-9;
/// Gap filling after the front runs out is tried below this many spheres.
pub(crate) const GAP_FILL_MAX_N: usize = 2000;
/// Random spots tried per gap-filling round.
const GAP_FILL_TRIES: usize = 4000;
/// Support ids at or above this are walls (`id - WALL` indexes the support walls).
const WALL: u32 = u32::MAX - 15;

#[derive(Clone, Copy, Debug)]
struct Cand {
    key: f64,
    seq: u64,
    pos: V3,
    r: f64,
    sup: [u32; 3],
}

impl PartialEq for Cand {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Cand {}
impl PartialOrd for Cand {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Cand {
    /// Reversed, so that the std max-heap pops the lowest key (then the oldest).
    fn cmp(&self, o: &Self) -> Ordering {
        o.key.total_cmp(&self.key).then(o.seq.cmp(&self.seq))
    }
}

struct Front<'a> {
    domain: &'a Domain,
    /// Walls a sphere may touch (the lid too: its candidates come last).
    walls: Vec<Wall>,
    c: Vec<V3>,
    r: Vec<f64>,
    grid: DynGrid,
    heap: BinaryHeap<Cand>,
    seq: u64,
    r_max: f64,
    nb: Vec<(V3, f64)>,
    /// Random key offsets: key = z + jitter × r × U(0, 1) (0 = strictly lowest first).
    jitter: f64,
    keys: rand::rngs::ChaCha8Rng,
}

impl<'a> Front<'a> {
    fn new(domain: &'a Domain, r_min: f64, r_max: f64, jitter: f64, key_seed: u64) -> Self {
        let (lo, hi) = domain.bounds();
        let vol = domain.volume_m3();
        // About two cells per sphere at most, whatever the size spread.
        let max_cells = ((vol / (r_min * r_min * r_min)) as usize).clamp(1, 1 << 26);
        let geom = GridGeom::new(lo, hi, 2.0 * r_max, max_cells);
        let walls = domain.walls();
        Self {
            domain,
            walls,
            c: Vec::new(),
            r: Vec::new(),
            grid: DynGrid::new(geom),
            heap: BinaryHeap::new(),
            seq: 0,
            r_max,
            nb: Vec::new(),
            jitter,
            keys: rand::SeedableRng::seed_from_u64(key_seed),
        }
    }

    /// Is a sphere at `p` of radius `r` inside and clear of every placed sphere?
    fn free(&self, p: &V3, r: f64) -> bool {
        let tol = TOL * r;
        if self.domain.wall_gap_m(p, r) < -tol {
            return false;
        }
        let mut ok = true;
        self.grid.for_near(p, r + self.r_max, |j| {
            let j = j as usize;
            let s = r + self.r[j] - tol;
            if ok && dist2(p, &self.c[j]) < s * s {
                ok = false;
            }
        });
        ok
    }

    /// Move a free sphere straight down until it touches a sphere or the floor
    /// (O(N): used only for small packings).
    fn drop_down(&self, p: V3, r: f64) -> V3 {
        let mut z = r;
        for (q, &rq) in self.c.iter().zip(&self.r) {
            let dxy2 = (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
            let s = r + rq;
            if dxy2 < s * s && q[2] < p[2] {
                let zc = q[2] + (s * s - dxy2).sqrt();
                if zc <= p[2] {
                    z = z.max(zc);
                }
            }
        }
        [p[0], p[1], z]
    }

    /// Positions of a sphere of radius `r` touching the three supports.
    fn solve(&self, sup: &[u32; 3], r: f64) -> geom::Sols {
        let mut sph: [(V3, f64); 3] = [([0.0; 3], 0.0); 3];
        let mut wl: [Wall; 3] = [Wall::CylinderSide { radius: 0.0 }; 3];
        let (mut ns, mut nw) = (0, 0);
        for &s in sup {
            if s >= WALL {
                wl[nw] = self.walls[(s - WALL) as usize];
                nw += 1;
            } else {
                sph[ns] = (self.c[s as usize], self.r[s as usize] + r);
                ns += 1;
            }
        }
        solve_kinds(&sph[..ns], &wl[..nw], r)
    }

    /// Put a sphere at `p` and queue the candidates (computed for radius `rg`) that
    /// touch it.
    fn place(&mut self, p: V3, rp: f64, rg: f64) {
        let id = self.c.len() as u32;
        // Neighbours that can share a candidate with p.
        let mut nb = std::mem::take(&mut self.nb);
        nb.clear();
        let mut nb_id: Vec<u32> = Vec::new();
        self.grid.for_near(&p, rp + self.r_max + 2.0 * rg, |j| {
            let ju = j as usize;
            let s = rp + self.r[ju] + 2.0 * rg;
            if dist2(&p, &self.c[ju]) <= s * s {
                nb.push((self.c[ju], self.r[ju]));
                nb_id.push(j);
            }
        });
        let near_walls: Vec<u32> = (0..self.walls.len() as u32)
            .filter(|&w| self.walls[w as usize].gap(&p, rp) <= 2.0 * rg)
            .collect();
        let tol = TOL * rg;
        let jit = self.jitter * rg;
        let mut keys = std::mem::replace(&mut self.keys, rand::SeedableRng::seed_from_u64(0));
        let mut push =
            |s: &geom::Sols, sup: [u32; 3], heap: &mut BinaryHeap<Cand>, seq: &mut u64| {
                for q in s.as_slice() {
                    if self.domain.wall_gap_m(q, rg) < -tol {
                        continue;
                    }
                    if nb.iter().any(|(c, r)| {
                        let m = rg + r - tol;
                        dist2(q, c) < m * m
                    }) {
                        continue;
                    }
                    *seq += 1;
                    let key = if jit > 0.0 {
                        q[2] + jit * keys.random::<f64>()
                    } else {
                        q[2]
                    };
                    heap.push(Cand {
                        key,
                        seq: *seq,
                        pos: *q,
                        r: rg,
                        sup,
                    });
                }
            };
        let mut heap = std::mem::take(&mut self.heap);
        let mut seq = self.seq;
        for i in 0..nb.len() {
            let (a, ra) = nb[i];
            for j in i + 1..nb.len() {
                let (b, rb) = nb[j];
                let m = ra + rb + 2.0 * rg;
                if dist2(&a, &b) <= m * m {
                    let s = geom::sss(&p, rp + rg, &a, ra + rg, &b, rb + rg);
                    push(&s, [id, nb_id[i], nb_id[j]], &mut heap, &mut seq);
                }
            }
            for &w in &near_walls {
                let wall = self.walls[w as usize];
                if wall.gap(&a, ra) <= 2.0 * rg {
                    let s = solve_kinds(&[(p, rp + rg), (a, ra + rg)], &[wall], rg);
                    push(&s, [id, nb_id[i], WALL + w], &mut heap, &mut seq);
                }
            }
        }
        for (k, &w1) in near_walls.iter().enumerate() {
            for &w2 in &near_walls[k + 1..] {
                let s = solve_kinds(
                    &[(p, rp + rg)],
                    &[self.walls[w1 as usize], self.walls[w2 as usize]],
                    rg,
                );
                push(&s, [id, WALL + w1, WALL + w2], &mut heap, &mut seq);
            }
        }
        self.keys = keys;
        self.heap = heap;
        self.seq = seq;
        self.nb = nb;
        self.grid.insert(id, &p);
        self.c.push(p);
        self.r.push(rp);
    }
}

/// Dispatch on the kinds of the supports; `sph` holds (centre, centre distance).
fn solve_kinds(sph: &[(V3, f64)], wl: &[Wall], r: f64) -> geom::Sols {
    // Offset of a plane wall for a centre: n · c = d + r.
    match (sph, wl) {
        ([a, b, c], []) => geom::sss(&a.0, a.1, &b.0, b.1, &c.0, c.1),
        ([a, b], [Wall::Plane { n, d }]) => geom::ssp(&a.0, a.1, &b.0, b.1, n, d + r),
        ([a, b], [Wall::CylinderSide { radius }]) => geom::ssc(&a.0, a.1, &b.0, b.1, radius - r),
        ([a], [Wall::Plane { n: n1, d: d1 }, Wall::Plane { n: n2, d: d2 }]) => {
            geom::spp(&a.0, a.1, n1, d1 + r, n2, d2 + r)
        }
        ([a], [Wall::Plane { n, d }, Wall::CylinderSide { radius }])
        | ([a], [Wall::CylinderSide { radius }, Wall::Plane { n, d }])
            if n[0] == 0.0 && n[1] == 0.0 =>
        {
            geom::spc(&a.0, a.1, (d + r) / n[2], radius - r)
        }
        _ => geom::Sols::default(),
    }
}

/// Fill `domain` by the advancing front. Returns the spheres in placement order.
pub(crate) fn pack<R: rand::Rng + ?Sized>(
    domain: &Domain,
    dist: &SizeDistribution,
    jitter: f64,
    rng: &mut R,
) -> Packing {
    let sampler = dist.sampler();
    let (r_min, r_max) = (dist.min_radius_m(), dist.max_radius_m());
    let mono = r_min == r_max;
    let nbuf = if mono { 1 } else { BUFFER };
    let mut buf: VecDeque<f64> = (0..nbuf).map(|_| sampler.sample(rng)).collect();
    let buf_min = |b: &VecDeque<f64>| b.iter().copied().fold(f64::INFINITY, f64::min);
    let mut f = Front::new(domain, r_min, r_max, jitter, rng.random::<u64>());

    // Seeds on the floor.
    let r0 = buf.pop_front().unwrap();
    buf.push_back(sampler.sample(rng));
    let first = match domain {
        Domain::Cylinder { radius_m, .. } => {
            let th = std::f64::consts::TAU * rng.random::<f64>();
            let (s, c) = th.sin_cos();
            [(radius_m - r0) * c, (radius_m - r0) * s, r0]
        }
        Domain::Box { .. } => {
            let mut p = domain.random_centre(r0, rng);
            p[2] = r0;
            p
        }
    };
    f.place(first, r0, buf_min(&buf));
    let floor_area = match domain {
        Domain::Cylinder { radius_m, .. } => std::f64::consts::PI * radius_m * radius_m,
        Domain::Box { size_m } => size_m[0] * size_m[1],
    };
    let r_mean = 0.5 * (r_min + r_max);
    let n_seeds = (SEED_COVERAGE * floor_area / (std::f64::consts::PI * r_mean * r_mean)) as usize;
    let mut placed_seeds = 1;
    for _ in 0..4 * n_seeds {
        if placed_seeds >= n_seeds {
            break;
        }
        let r = buf[0];
        let mut p = domain.random_centre(r, rng);
        p[2] = r;
        if f.free(&p, r) {
            buf.pop_front();
            buf.push_back(sampler.sample(rng));
            f.place(p, r, buf_min(&buf));
            placed_seeds += 1;
        }
    }

    // Advance the front.
    loop {
        let Some(cand) = f.heap.pop() else {
            // Gap filling (small packings only): a pocket reachable only through a
            // position touching fewer than three objects. Try random free spots; drop
            // the first found straight down until it touches something, place it, and
            // let the front go on from there.
            if f.c.len() >= GAP_FILL_MAX_N {
                break;
            }
            let r = buf[0];
            let mut found = None;
            for _ in 0..GAP_FILL_TRIES {
                let p = domain.random_centre(r, rng);
                if f.free(&p, r) {
                    found = Some(f.drop_down(p, r));
                    break;
                }
            }
            let Some(p) = found else { break };
            buf.pop_front();
            buf.push_back(sampler.sample(rng));
            let rg = buf_min(&buf);
            f.place(p, r, rg);
            continue;
        };
        let mut hit = None;
        for (k, &r) in buf.iter().enumerate() {
            if r == cand.r {
                if f.free(&cand.pos, r) {
                    hit = Some((k, cand.pos, r));
                    break;
                }
                continue;
            }
            let s = f.solve(&cand.sup, r);
            let best = s
                .as_slice()
                .iter()
                .copied()
                .min_by(|a, b| dist2(a, &cand.pos).total_cmp(&dist2(b, &cand.pos)));
            if let Some(p) = best
                && f.free(&p, r)
            {
                hit = Some((k, p, r));
                break;
            }
        }
        if let Some((k, p, r)) = hit {
            buf.remove(k);
            buf.push_back(sampler.sample(rng));
            let rg = buf_min(&buf);
            f.place(p, r, rg);
        }
    }
    Packing {
        centers: f.c,
        radii: f.r,
    }
}
