//! Recursive coordinate bisection: the ranks are halved, and each half's region is cut
//! across its longest extent where the work splits in the halves' shares, down to one
//! rank per box. Slabs (one cut per rank boundary, along one axis) cannot go past a
//! few dozen ranks on a specimen: a slab thinner than the ghost reach has ghosts on
//! both sides from its neighbours' neighbours; boxes keep their ghost shell a surface.
//!
//! Holds the tree, building it (collective) and the queries a redistribution asks
//! (who owns a point, which ranks' boxes come within a distance of it). Not here: what
//! moves between ranks ([`super::DistWorld`]'s redistribution).

use super::comm::{Comm, Reader, Writer};
use crate::engine::state::Vec3;

/// A node of the tree.
#[derive(Clone, Debug, PartialEq)]
enum Node {
    /// Points with `x[axis] < at` go to `left`, the others to `right` (node indices).
    Cut {
        axis: usize,
        at: f64,
        left: usize,
        right: usize,
    },
    /// One rank's box.
    Rank(u32),
    /// Ranks `from..to`, not yet cut (while building).
    Pending { from: u32, to: u32 },
}

/// The boxes of every rank, as a tree of cuts.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Tree {
    nodes: Vec<Node>,
}

impl Tree {
    /// The node a point falls in (a rank, or a pending node while building).
    fn leaf(&self, x: &Vec3) -> usize {
        let mut n = 0;
        while let Node::Cut {
            axis,
            at,
            left,
            right,
        } = self.nodes[n]
        {
            n = if x[axis] < at { left } else { right };
        }
        n
    }

    /// The rank whose box holds `x`.
    pub(crate) fn owner(&self, x: &Vec3) -> u32 {
        match self.nodes[self.leaf(x)] {
            Node::Rank(r) => r,
            _ => unreachable!("a built tree has no pending node"),
        }
    }

    /// Every rank whose box comes within `g` of `x` along each axis (the box of the
    /// points within `g` of it), ascending, into `out`.
    pub(crate) fn ranks_near(&self, x: &Vec3, g: f64, out: &mut Vec<u32>) {
        let start = out.len();
        let mut stack = vec![0usize];
        while let Some(n) = stack.pop() {
            match self.nodes[n] {
                Node::Cut {
                    axis,
                    at,
                    left,
                    right,
                } => {
                    if x[axis] - g < at {
                        stack.push(left);
                    }
                    if x[axis] + g >= at {
                        stack.push(right);
                    }
                }
                Node::Rank(r) => out.push(r),
                Node::Pending { .. } => unreachable!("a built tree has no pending node"),
            }
        }
        out[start..].sort_unstable();
    }

    /// Rank `r`'s box: its lower and upper bounds along each axis (infinite where no
    /// cut bounds it).
    pub(crate) fn rank_box(&self, r: u32) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::NEG_INFINITY; 3];
        let mut hi = [f64::INFINITY; 3];
        self.bound(0, r, &mut lo, &mut hi);
        (lo, hi)
    }

    fn bound(&self, n: usize, r: u32, lo: &mut [f64; 3], hi: &mut [f64; 3]) -> bool {
        match self.nodes[n] {
            Node::Rank(x) => x == r,
            Node::Pending { .. } => false,
            Node::Cut {
                axis,
                at,
                left,
                right,
            } => {
                let (l, h) = (*lo, *hi);
                hi[axis] = hi[axis].min(at);
                if self.bound(left, r, lo, hi) {
                    return true;
                }
                (*lo, *hi) = (l, h);
                lo[axis] = lo[axis].max(at);
                if self.bound(right, r, lo, hi) {
                    return true;
                }
                (*lo, *hi) = (l, h);
                false
            }
        }
    }

    /// Builds the tree over the ranks of `comm` from every rank's `points` (its owned
    /// particles' positions and work), each rank's box holding work in proportion to
    /// `share` (one per rank). Collective: every rank gets the same tree. Two
    /// exchanges per level: the pending nodes' bounding boxes, then their histograms
    /// along the chosen axes.
    pub(crate) fn build<C: Comm>(comm: &mut C, points: &[(Vec3, u64)], share: &[f64]) -> Tree {
        let size = comm.size() as u32;
        let mut t = Tree {
            nodes: vec![if size == 1 {
                Node::Rank(0)
            } else {
                Node::Pending { from: 0, to: size }
            }],
        };
        loop {
            let pending: Vec<usize> = (0..t.nodes.len())
                .filter(|&n| matches!(t.nodes[n], Node::Pending { .. }))
                .collect();
            if pending.is_empty() {
                return t;
            }
            let slot = |n: usize| pending.binary_search(&n).ok();
            let at: Vec<Option<usize>> = points.iter().map(|(x, _)| slot(t.leaf(x))).collect();
            // The pending nodes' bounding boxes over every rank.
            let mut lo = vec![[f64::INFINITY; 3]; pending.len()];
            let mut hi = vec![[f64::NEG_INFINITY; 3]; pending.len()];
            for ((x, _), s) in points.iter().zip(&at) {
                if let Some(s) = *s {
                    for a in 0..3 {
                        lo[s][a] = lo[s][a].min(x[a]);
                        hi[s][a] = hi[s][a].max(x[a]);
                    }
                }
            }
            let mut w = Writer::default();
            for s in 0..pending.len() {
                w.f64s(&lo[s]);
                w.f64s(&hi[s]);
            }
            for buf in comm.all_gather(w.0) {
                let mut r = Reader::new(&buf);
                for (l, h) in lo.iter_mut().zip(hi.iter_mut()) {
                    for c in l.iter_mut() {
                        *c = c.min(r.f64());
                    }
                    for c in h.iter_mut() {
                        *c = c.max(r.f64());
                    }
                }
            }
            // Each node is cut across its longest extent.
            let axis: Vec<usize> = (0..pending.len())
                .map(|s| {
                    let e = |a: usize| (hi[s][a] - lo[s][a]).max(0.0);
                    (0..3).fold(0, |b, a| if e(a) > e(b) { a } else { b })
                })
                .collect();
            let bins = (BINS / pending.len()).max(MIN_BINS);
            let width: Vec<f64> = (0..pending.len())
                .map(|s| {
                    let e = hi[s][axis[s]] - lo[s][axis[s]];
                    if e > 0.0 { e / bins as f64 } else { 1.0 }
                })
                .collect();
            let bin = |s: usize, z: f64| (((z - lo[s][axis[s]]) / width[s]) as usize).min(bins - 1);
            let mut counts = vec![0u64; pending.len() * bins];
            for ((x, work), s) in points.iter().zip(&at) {
                if let Some(s) = *s {
                    counts[s * bins + bin(s, x[axis[s]])] += work;
                }
            }
            let total = comm.sum_u64s(&counts);
            for (s, &n) in pending.iter().enumerate() {
                let Node::Pending { from, to } = t.nodes[n] else {
                    unreachable!("a pending node")
                };
                let mid = from + (to - from) / 2;
                let part = |a: u32, b: u32| share[a as usize..b as usize].iter().sum::<f64>();
                let hist = &total[s * bins..(s + 1) * bins];
                let all: u64 = hist.iter().sum();
                let target = (all as f64 * (part(from, mid) / part(from, to))) as u64;
                let (mut acc, mut b) = (0u64, 0usize);
                while b < bins && acc + hist[b] <= target {
                    acc += hist[b];
                    b += 1;
                }
                let cut = lo[s][axis[s]] + width[s] * b as f64;
                let child = |from: u32, to: u32| {
                    if to - from == 1 {
                        Node::Rank(from)
                    } else {
                        Node::Pending { from, to }
                    }
                };
                let left = t.nodes.len();
                t.nodes.push(child(from, mid));
                t.nodes.push(child(mid, to));
                t.nodes[n] = Node::Cut {
                    axis: axis[s],
                    // A node no owned particle falls in has no extent (its bounds
                    // stay infinite): any finite cut will do, nothing is owned there.
                    at: if cut.is_finite() { cut } else { 0.0 },
                    left,
                    right: left + 1,
                };
            }
        }
    }
}

/// Histogram bins shared by a level's pending nodes.
const BINS: usize = 4096;
/// The fewest bins a node's histogram has.
const MIN_BINS: usize = 256;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dist::ThreadComm;

    /// Four ranks over a 2 × 1.2 × 0.9 box of points: the first cut halves the long side,
    /// each half is then cut across its own longest side; every point has one owner, the
    /// owners' work is equal to a bin, and a point's near ranks include its owner and
    /// every box within reach.
    #[test]
    fn four_boxes_of_equal_work() {
        let mut pts = Vec::new();
        for i in 0..40 {
            for j in 0..24 {
                for k in 0..10 {
                    pts.push((
                        Vec3::new(i as f64 * 0.05, j as f64 * 0.05, k as f64 * 0.1),
                        1u64,
                    ));
                }
            }
        }
        let trees: Vec<Tree> = std::thread::scope(|s| {
            let hs: Vec<_> = ThreadComm::group(4)
                .into_iter()
                .map(|mut c| {
                    // Each rank holds a quarter of the points, interleaved.
                    let r = c.rank();
                    let mine: Vec<_> = pts.iter().skip(r).step_by(4).copied().collect();
                    s.spawn(move || Tree::build(&mut c, &mine, &[1.0; 4]))
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        assert!(
            trees.iter().all(|t| *t == trees[0]),
            "the same tree on every rank"
        );
        let t = &trees[0];
        let Node::Cut { axis, at, .. } = t.nodes[0] else {
            panic!("a cut at the root")
        };
        assert_eq!(axis, 0);
        assert!((at - 1.0).abs() < 2e-3, "first cut at {at}");
        let mut per = [0usize; 4];
        for (x, _) in &pts {
            per[t.owner(x) as usize] += 1;
        }
        for p in per {
            assert!(p.abs_diff(2400) <= 40, "{per:?}");
        }
        // The second cuts run across y, each half's longest side (0.95, 1.15, 0.9).
        let (lo, hi) = t.rank_box(0);
        assert_eq!(lo, [f64::NEG_INFINITY; 3]);
        assert!(
            hi[0] == at && hi[1].is_finite() && hi[2].is_infinite(),
            "{hi:?}"
        );
        let mut near = Vec::new();
        t.ranks_near(&Vec3::new(at - 0.01, 0.0, 0.0), 0.02, &mut near);
        assert!(near.contains(&0) && near.contains(&2), "{near:?}");
        near.clear();
        t.ranks_near(&Vec3::new(0.1, 0.1, 0.5), 0.02, &mut near);
        assert_eq!(near, vec![t.owner(&Vec3::new(0.1, 0.1, 0.5))]);
    }
}
