//! Closed-form (and one numeric) placements of a sphere touching three objects.
//!
//! A sphere of radius `r` touches sphere `(a, ra)` when its centre lies on the sphere of
//! radius `ra + r` around `a`; it touches plane wall `n · x ≥ d` when `n · c = d + r`;
//! it touches the inside of the cylinder `x² + y² ≤ R²` when `|c_xy| = R − r`. A
//! placement is an intersection of three such surfaces (Feng, Han & Owen 2003, §3,
//! "closed-form" solutions), with at most two points, four for the cylinder.

/// A point as the packer stores it.
pub(crate) type V3 = [f64; 3];
/// The same as nalgebra's vector, for the algebra.
type Vec3 = nalgebra::Vector3<f64>;

#[inline]
fn v(a: &V3) -> Vec3 {
    Vec3::from(*a)
}

#[inline]
pub(crate) fn dist2(a: &V3, b: &V3) -> f64 {
    (v(a) - v(b)).norm_squared()
}

/// Up to four solutions.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Sols {
    pub(crate) n: usize,
    pub(crate) p: [V3; 4],
}

impl Sols {
    #[inline]
    fn push(&mut self, p: Vec3) {
        if self.n < 4 && p.iter().all(|x| x.is_finite()) {
            self.p[self.n] = p.into();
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
    let (a, b, c) = (v(a), v(b), v(c));
    let mut s = Sols::default();
    let ab = b - a;
    let d2 = ab.norm_squared();
    if d2 == 0.0 {
        return s;
    }
    let d = d2.sqrt();
    let ex = ab * (1.0 / d);
    let ac = c - a;
    let i = ex.dot(&ac);
    let t = ac - ex * i;
    let j2 = t.norm_squared();
    if j2 <= 1e-24 * d2 {
        return s; // collinear centres
    }
    let j = j2.sqrt();
    let ey = t * (1.0 / j);
    let ez = ex.cross(&ey);
    let x = (ra * ra - rb * rb + d2) / (2.0 * d);
    let y = (ra * ra - rc * rc + i * i + j2 - 2.0 * i * x) / (2.0 * j);
    let Some(z) = root(ra * ra - x * x - y * y, ra * ra) else {
        return s;
    };
    let base = a + (ex * x + ey * y);
    s.push(base + ez * z);
    if z > 0.0 {
        s.push(base - ez * z);
    }
    s
}

/// Points in the plane `n · x = h` (n unit) at distance `ra` from `a` and `rb` from `b`.
pub(crate) fn ssp(a: &V3, ra: f64, b: &V3, rb: f64, n: &V3, h: f64) -> Sols {
    let (a, b, n) = (v(a), v(b), v(n));
    let mut s = Sols::default();
    let da = n.dot(&a) - h;
    let db = n.dot(&b) - h;
    let (Some(pa), Some(pb)) = (
        root(ra * ra - da * da, ra * ra),
        root(rb * rb - db * db, rb * rb),
    ) else {
        return s;
    };
    let a2 = a - n * da;
    let b2 = b - n * db;
    circle_circle(&a2, pa, &b2, pb, &n, &mut s);
    s
}

/// Two circles in a common plane with unit normal `n`.
fn circle_circle(a: &Vec3, ra: f64, b: &Vec3, rb: f64, n: &Vec3, s: &mut Sols) {
    let ab = b - a;
    let d2 = ab.norm_squared();
    if d2 == 0.0 {
        return;
    }
    let d = d2.sqrt();
    let e = ab * (1.0 / d);
    let x = (ra * ra - rb * rb + d2) / (2.0 * d);
    let Some(y) = root(ra * ra - x * x, ra * ra) else {
        return;
    };
    let f = n.cross(&e);
    let base = a + e * x;
    s.push(base + f * y);
    if y > 0.0 {
        s.push(base - f * y);
    }
}

/// Points on the planes `n1 · x = h1`, `n2 · x = h2` (unit normals) at distance `ra`
/// from `a`.
pub(crate) fn spp(a: &V3, ra: f64, n1: &V3, h1: f64, n2: &V3, h2: f64) -> Sols {
    let (a, n1, n2) = (v(a), v(n1), v(n2));
    let mut s = Sols::default();
    let u = n1.cross(&n2);
    let u2 = u.norm_squared();
    if u2 < 1e-12 {
        return s; // parallel planes
    }
    let c12 = n1.dot(&n2);
    let p = (n1 * (h1 - h2 * c12) + n2 * (h2 - h1 * c12)) * (1.0 / u2);
    let u = u * (1.0 / u2.sqrt());
    let w = a - p;
    let t0 = u.dot(&w);
    let Some(q) = root(ra * ra - w.norm_squared() + t0 * t0, ra * ra) else {
        return s;
    };
    s.push(p + u * (t0 + q));
    if q > 0.0 {
        s.push(p + u * (t0 - q));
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
    let z = Vec3::new(0.0, 0.0, 1.0);
    circle_circle(
        &Vec3::new(0.0, 0.0, h),
        rc,
        &Vec3::new(a[0], a[1], h),
        pa,
        &z,
        &mut s,
    );
    s
}

/// Points at distance `ra` from `a`, `rb` from `b` and `rc` from the z axis: the circle
/// of the two spheres against the cylinder, found numerically (sign changes of
/// `x² + y² − rc²` at 96 angles, then bisection to machine precision).
pub(crate) fn ssc(a: &V3, ra: f64, b: &V3, rb: f64, rc: f64) -> Sols {
    let (a, b) = (v(a), v(b));
    let mut s = Sols::default();
    let ab = b - a;
    let d2 = ab.norm_squared();
    if d2 == 0.0 {
        return s;
    }
    let d = d2.sqrt();
    let e = ab * (1.0 / d);
    let x = (ra * ra - rb * rb + d2) / (2.0 * d);
    let Some(rho) = root(ra * ra - x * x, ra * ra) else {
        return s;
    };
    if rho == 0.0 {
        return s;
    }
    let m = a + e * x;
    // Basis perpendicular to e.
    let t = if e[0].abs() < 0.9 {
        Vec3::new(1.0, 0.0, 0.0)
    } else {
        Vec3::new(0.0, 1.0, 0.0)
    };
    let u = e.cross(&t);
    let u = u * (1.0 / u.norm_squared().sqrt());
    let v = e.cross(&u);
    let pt = |th: f64| -> Vec3 {
        let (sn, cs) = th.sin_cos();
        m + (u * (rho * cs) + v * (rho * sn))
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
