//! Closed-form (and one numeric) placements of a sphere touching three objects.
//!
//! A sphere of radius `r` touches sphere `(a, ra)` when its centre lies on the sphere of
//! radius `ra + r` around `a`; it touches plane wall `n · x ≥ d` when `n · c = d + r`;
//! it touches the inside of the cylinder `x² + y² ≤ R²` when `|c_xy| = R − r`. A
//! placement is an intersection of three such surfaces (Feng, Han & Owen 2003, §3,
//! "closed-form" solutions), with at most two points, four for the cylinder.

pub(crate) type V3 = [f64; 3];

#[inline]
pub(crate) fn sub(a: &V3, b: &V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub(crate) fn add(a: &V3, b: &V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline]
pub(crate) fn scale(a: &V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline]
pub(crate) fn dot(a: &V3, b: &V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub(crate) fn cross(a: &V3, b: &V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
#[inline]
pub(crate) fn norm2(a: &V3) -> f64 {
    dot(a, a)
}
#[inline]
pub(crate) fn dist2(a: &V3, b: &V3) -> f64 {
    norm2(&sub(a, b))
}

/// Up to four solutions.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Sols {
    pub(crate) n: usize,
    pub(crate) p: [V3; 4],
}

impl Sols {
    #[inline]
    fn push(&mut self, p: V3) {
        if self.n < 4 && p.iter().all(|x| x.is_finite()) {
            self.p[self.n] = p;
            self.n += 1;
        }
    }
    pub(crate) fn as_slice(&self) -> &[V3] {
        &self.p[..self.n]
    }
}

/// Relative tolerance under which a slightly negative discriminant is a tangency.
const TANGENT_EPS: f64 = 1e-10;

#[inline]
fn root(disc: f64, scale2: f64) -> Option<f64> {
    if disc >= 0.0 {
        Some(disc.sqrt())
    } else if disc > -TANGENT_EPS * scale2 {
        Some(0.0)
    } else {
        None
    }
}

/// Points at distance `ra`, `rb`, `rc` from `a`, `b`, `c` (trilateration).
pub(crate) fn sss(a: &V3, ra: f64, b: &V3, rb: f64, c: &V3, rc: f64) -> Sols {
    let mut s = Sols::default();
    let ab = sub(b, a);
    let d2 = norm2(&ab);
    if d2 == 0.0 {
        return s;
    }
    let d = d2.sqrt();
    let ex = scale(&ab, 1.0 / d);
    let ac = sub(c, a);
    let i = dot(&ex, &ac);
    let t = sub(&ac, &scale(&ex, i));
    let j2 = norm2(&t);
    if j2 <= 1e-24 * d2 {
        return s; // collinear centres
    }
    let j = j2.sqrt();
    let ey = scale(&t, 1.0 / j);
    let ez = cross(&ex, &ey);
    let x = (ra * ra - rb * rb + d2) / (2.0 * d);
    let y = (ra * ra - rc * rc + i * i + j2 - 2.0 * i * x) / (2.0 * j);
    let Some(z) = root(ra * ra - x * x - y * y, ra * ra) else {
        return s;
    };
    let base = add(a, &add(&scale(&ex, x), &scale(&ey, y)));
    s.push(add(&base, &scale(&ez, z)));
    if z > 0.0 {
        s.push(sub(&base, &scale(&ez, z)));
    }
    s
}

/// Points in the plane `n · x = h` (n unit) at distance `ra` from `a` and `rb` from `b`.
pub(crate) fn ssp(a: &V3, ra: f64, b: &V3, rb: f64, n: &V3, h: f64) -> Sols {
    let mut s = Sols::default();
    let da = dot(n, a) - h;
    let db = dot(n, b) - h;
    let (Some(pa), Some(pb)) = (
        root(ra * ra - da * da, ra * ra),
        root(rb * rb - db * db, rb * rb),
    ) else {
        return s;
    };
    let a2 = sub(a, &scale(n, da));
    let b2 = sub(b, &scale(n, db));
    circle_circle(&a2, pa, &b2, pb, n, &mut s);
    s
}

/// Two circles in a common plane with unit normal `n`.
fn circle_circle(a: &V3, ra: f64, b: &V3, rb: f64, n: &V3, s: &mut Sols) {
    let ab = sub(b, a);
    let d2 = norm2(&ab);
    if d2 == 0.0 {
        return;
    }
    let d = d2.sqrt();
    let e = scale(&ab, 1.0 / d);
    let x = (ra * ra - rb * rb + d2) / (2.0 * d);
    let Some(y) = root(ra * ra - x * x, ra * ra) else {
        return;
    };
    let f = cross(n, &e);
    let base = add(a, &scale(&e, x));
    s.push(add(&base, &scale(&f, y)));
    if y > 0.0 {
        s.push(sub(&base, &scale(&f, y)));
    }
}

/// Points on the planes `n1 · x = h1`, `n2 · x = h2` (unit normals) at distance `ra`
/// from `a`.
pub(crate) fn spp(a: &V3, ra: f64, n1: &V3, h1: f64, n2: &V3, h2: f64) -> Sols {
    let mut s = Sols::default();
    let u = cross(n1, n2);
    let u2 = norm2(&u);
    if u2 < 1e-12 {
        return s; // parallel planes
    }
    let c12 = dot(n1, n2);
    let p = scale(
        &add(&scale(n1, h1 - h2 * c12), &scale(n2, h2 - h1 * c12)),
        1.0 / u2,
    );
    let u = scale(&u, 1.0 / u2.sqrt());
    let w = sub(a, &p);
    let t0 = dot(&u, &w);
    let Some(q) = root(ra * ra - norm2(&w) + t0 * t0, ra * ra) else {
        return s;
    };
    s.push(add(&p, &scale(&u, t0 + q)));
    if q > 0.0 {
        s.push(add(&p, &scale(&u, t0 - q)));
    }
    s
}

/// Points in the horizontal plane `z = h` at distance `ra` from `a` and at distance
/// `rc` from the z axis.
pub(crate) fn spc(a: &V3, ra: f64, h: f64, rc: f64) -> Sols {
    let mut s = Sols::default();
    let dz = a[2] - h;
    let Some(pa) = root(ra * ra - dz * dz, ra * ra) else {
        return s;
    };
    let z = [0.0, 0.0, 1.0];
    circle_circle(&[0.0, 0.0, h], rc, &[a[0], a[1], h], pa, &z, &mut s);
    s
}

/// Points at distance `ra` from `a`, `rb` from `b` and `rc` from the z axis: the circle
/// of the two spheres against the cylinder, found numerically (sign changes of
/// `x² + y² − rc²` at 96 angles, then bisection to machine precision).
pub(crate) fn ssc(a: &V3, ra: f64, b: &V3, rb: f64, rc: f64) -> Sols {
    let mut s = Sols::default();
    let ab = sub(b, a);
    let d2 = norm2(&ab);
    if d2 == 0.0 {
        return s;
    }
    let d = d2.sqrt();
    let e = scale(&ab, 1.0 / d);
    let x = (ra * ra - rb * rb + d2) / (2.0 * d);
    let Some(rho) = root(ra * ra - x * x, ra * ra) else {
        return s;
    };
    if rho == 0.0 {
        return s;
    }
    let m = add(a, &scale(&e, x));
    // Basis perpendicular to e.
    let t = if e[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let u = cross(&e, &t);
    let u = scale(&u, 1.0 / norm2(&u).sqrt());
    let v = cross(&e, &u);
    let pt = |th: f64| -> V3 {
        let (sn, cs) = th.sin_cos();
        add(&m, &add(&scale(&u, rho * cs), &scale(&v, rho * sn)))
    };
    let g = |th: f64| -> f64 {
        let p = pt(th);
        p[0] * p[0] + p[1] * p[1] - rc * rc
    };
    // Quick reject: the circle's xy distance from the axis is within [|m_xy| - rho,
    // |m_xy| + rho].
    let mxy = (m[0] * m[0] + m[1] * m[1]).sqrt();
    if mxy + rho < rc || mxy - rho > rc {
        return s;
    }
    const K: usize = 96;
    let step = std::f64::consts::TAU / K as f64;
    let mut g0 = g(0.0);
    for k in 0..K {
        let (t0, t1) = (k as f64 * step, (k + 1) as f64 * step);
        let g1 = g(t1);
        if g0 == 0.0 {
            s.push(pt(t0));
        } else if g0 * g1 < 0.0 {
            let (mut lo, mut hi, mut glo) = (t0, t1, g0);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                let gm = g(mid);
                if gm == 0.0 {
                    lo = mid;
                    hi = mid;
                    break;
                }
                if (gm < 0.0) == (glo < 0.0) {
                    lo = mid;
                    glo = gm;
                } else {
                    hi = mid;
                }
            }
            s.push(pt(0.5 * (lo + hi)));
        }
        g0 = g1;
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn trilateration_touches_all_three() {
        let (a, b, c) = ([0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [1.0, 1.7, 0.3]);
        let s = sss(&a, 2.0, &b, 2.0, &c, 2.0);
        assert_eq!(s.n, 2);
        for p in s.as_slice() {
            assert!(close(dist2(p, &a).sqrt(), 2.0));
            assert!(close(dist2(p, &b).sqrt(), 2.0));
            assert!(close(dist2(p, &c).sqrt(), 2.0));
        }
    }

    #[test]
    fn sphere_sphere_plane_and_planes() {
        let n = [0.0, 0.0, 1.0];
        let s = ssp(&[0.0, 0.0, 1.0], 2.0, &[2.0, 0.0, 1.0], 2.0, &n, 1.0);
        assert_eq!(s.n, 2);
        for p in s.as_slice() {
            assert!(close(p[2], 1.0) && close(p[0], 1.0));
        }
        let s = spp(
            &[1.0, 1.0, 1.0],
            2.0,
            &[0.0, 0.0, 1.0],
            1.0,
            &[1.0, 0.0, 0.0],
            1.0,
        );
        assert_eq!(s.n, 2);
        for p in s.as_slice() {
            assert!(close(p[2], 1.0) && close(p[0], 1.0) && close(dist2(p, &[1.0, 1.0, 1.0]), 4.0));
        }
    }

    #[test]
    fn cylinder_solutions_lie_on_the_cylinder() {
        let s = spc(&[3.0, 0.0, 1.0], 2.0, 1.0, 4.0);
        assert_eq!(s.n, 2);
        for p in s.as_slice() {
            assert!(close((p[0] * p[0] + p[1] * p[1]).sqrt(), 4.0));
            assert!(close(dist2(p, &[3.0, 0.0, 1.0]).sqrt(), 2.0));
        }
        let (a, b) = ([3.0, 0.0, 1.0], [3.0, 2.0, 1.0]);
        let s = ssc(&a, 2.0, &b, 2.0, 4.0);
        assert!(s.n >= 2, "{}", s.n);
        for p in s.as_slice() {
            assert!((((p[0] * p[0] + p[1] * p[1]).sqrt()) - 4.0).abs() < 1e-9);
            assert!(close(dist2(p, &a).sqrt(), 2.0));
            assert!(close(dist2(p, &b).sqrt(), 2.0));
        }
    }
}
