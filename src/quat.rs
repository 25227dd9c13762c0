//! Unit quaternions in f64: the rotation arithmetic the feature map and the resampler share
//! (Euler channels to quaternions and back, in any of the six intrinsic orders BVH uses).

/// A unit quaternion `w + xi + yj + zk` in f64 (the product of three f32 Euler
/// rotations loses too much in f32 near the hemisphere boundary).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Quat {
    pub(crate) w: f64,
    pub(crate) x: f64,
    pub(crate) y: f64,
    pub(crate) z: f64,
}

impl Quat {
    pub(crate) const IDENTITY: Quat = Quat {
        w: 1.0,
        x: 0.0,
        y: 0.0,
        z: 0.0,
    };

    pub(crate) fn axis_angle(axis: u8, rad: f64) -> Quat {
        let (s, c) = (rad * 0.5).sin_cos();
        match axis {
            0 => Quat {
                w: c,
                x: s,
                y: 0.0,
                z: 0.0,
            },
            1 => Quat {
                w: c,
                x: 0.0,
                y: s,
                z: 0.0,
            },
            _ => Quat {
                w: c,
                x: 0.0,
                y: 0.0,
                z: s,
            },
        }
    }

    /// Hamilton product `self · o`: rotation `o` applied first in `self`'s frame,
    /// which is how BVH composes channels (`R = R_first · R_second · R_third`).
    pub(crate) fn mul(self, o: Quat) -> Quat {
        Quat {
            w: self.w * o.w - self.x * o.x - self.y * o.y - self.z * o.z,
            x: self.w * o.x + self.x * o.w + self.y * o.z - self.z * o.y,
            y: self.w * o.y - self.x * o.z + self.y * o.w + self.z * o.x,
            z: self.w * o.z + self.x * o.y - self.y * o.x + self.z * o.w,
        }
    }

    pub(crate) fn conj(self) -> Quat {
        Quat {
            w: self.w,
            x: -self.x,
            y: -self.y,
            z: -self.z,
        }
    }

    /// The twist about world `Y` in `q = twist · swing`: the facing direction.
    pub(crate) fn yaw(self) -> Quat {
        let n = (self.w * self.w + self.y * self.y).sqrt();
        if n < 1e-12 {
            // Swing of 180°: the facing is undefined; keep the pose as it is.
            return Quat::IDENTITY;
        }
        Quat {
            w: self.w / n,
            x: 0.0,
            y: self.y / n,
            z: 0.0,
        }
    }

    pub(crate) fn rotate(self, v: [f64; 3]) -> [f64; 3] {
        let p = Quat {
            w: 0.0,
            x: v[0],
            y: v[1],
            z: v[2],
        };
        let r = self.mul(p).mul(self.conj());
        [r.x, r.y, r.z]
    }

    /// The representative of `±q` with `w ≥ 0`; on `w = 0` the first non-zero of
    /// `x, y, z` is made positive, so equal rotations always give equal quaternions.
    pub(crate) fn canonical(self) -> Quat {
        let n = (self.w * self.w + self.x * self.x + self.y * self.y + self.z * self.z).sqrt();
        let q = Quat {
            w: self.w / n,
            x: self.x / n,
            y: self.y / n,
            z: self.z / n,
        };
        let key = [q.w, q.x, q.y, q.z]
            .into_iter()
            .find(|v| v.abs() > 1e-12)
            .unwrap_or(1.0);
        if key < 0.0 {
            Quat {
                w: -q.w,
                x: -q.x,
                y: -q.y,
                z: -q.z,
            }
        } else {
            q
        }
    }

    /// Rotation vector (axis · angle in radians) of a canonical quaternion.
    pub(crate) fn log(self) -> [f64; 3] {
        let s = (self.x * self.x + self.y * self.y + self.z * self.z).sqrt();
        if s < 1e-12 {
            return [0.0; 3];
        }
        let angle = 2.0 * s.atan2(self.w);
        let k = angle / s;
        [self.x * k, self.y * k, self.z * k]
    }

    /// Euler angles (radians) in the intrinsic order of `rot` (axes of the joint's
    /// channels), via the rotation matrix. Orders with fewer than three channels are
    /// filled greedily, which is exact when the rotation is expressible.
    pub(crate) fn to_euler(self, rot: &[(usize, u8)]) -> [f64; 3] {
        let m = self.matrix();
        let mut out = [0.0; 3];
        if rot.len() == 3 {
            let (i, j, k) = (rot[0].1 as usize, rot[1].1 as usize, rot[2].1 as usize);
            // R = R_i(a) R_j(b) R_k(c) for a permutation (i, j, k) of the axes.
            let sign = if (j + 3 - i) % 3 == 1 { 1.0 } else { -1.0 };
            let b = (sign * m[i][k]).clamp(-1.0, 1.0).asin();
            let a = (-sign * m[j][k]).atan2(m[k][k]);
            let c = (-sign * m[i][j]).atan2(m[i][i]);
            out = [a, b, c];
        } else {
            // Fewer channels: only the twist about each present axis survives.
            for (r, &(_, ax)) in rot.iter().enumerate() {
                let v = [self.x, self.y, self.z][ax as usize];
                out[r] = 2.0 * v.atan2(self.w);
            }
        }
        out
    }

    /// The rotation of Euler angles in degrees about `axes` (0 = X, 1 = Y, 2 = Z), composed
    /// intrinsically in that order as BVH does.
    pub(crate) fn from_euler_degrees(axes: &[u8], degrees: impl Iterator<Item = f64>) -> Quat {
        axes.iter().zip(degrees).fold(Quat::IDENTITY, |q, (&a, d)| {
            q.mul(Quat::axis_angle(a, d.to_radians()))
        })
    }

    /// The four components scaled to unit length (a sender's quaternion is seldom exactly
    /// unit); the identity when they are all zero.
    pub(crate) fn normalized(self) -> Quat {
        let n = self.dot(self).sqrt();
        if n.is_nan() || n <= 1e-12 || !n.is_finite() {
            return Quat::IDENTITY;
        }
        Quat {
            w: self.w / n,
            x: self.x / n,
            y: self.y / n,
            z: self.z / n,
        }
    }

    /// The 4-D dot product: the cosine of half the angle between two unit rotations, its
    /// sign saying which hemisphere `o` lies in.
    pub(crate) fn dot(self, o: Quat) -> f64 {
        self.w * o.w + self.x * o.x + self.y * o.y + self.z * o.z
    }

    /// Spherical linear interpolation from `self` (`u = 0`) to `o` (`u = 1`) along the
    /// shorter arc (`o` and `−o` are one rotation), at constant angular speed.
    pub(crate) fn slerp(self, o: Quat, u: f64) -> Quat {
        let mut d = self.dot(o);
        let o = if d < 0.0 {
            d = -d;
            Quat {
                w: -o.w,
                x: -o.x,
                y: -o.y,
                z: -o.z,
            }
        } else {
            o
        };
        let (ka, kb) = if d > 1.0 - 1e-12 {
            // Nearly equal: the arc is a line to f64 precision.
            (1.0 - u, u)
        } else {
            let theta = d.min(1.0).acos();
            let s = theta.sin();
            (((1.0 - u) * theta).sin() / s, (u * theta).sin() / s)
        };
        Quat {
            w: ka * self.w + kb * o.w,
            x: ka * self.x + kb * o.x,
            y: ka * self.y + kb * o.y,
            z: ka * self.z + kb * o.z,
        }
        .normalized()
    }

    /// Of the Euler triples equal to `e` (degrees: each angle ± 360°, and the
    /// gimbal-equivalent `(a + 180, 180 − b, c + 180)`), the one nearest `reference`: what
    /// keeps a curve of angles continuous when a rotation is turned back into angles.
    pub(crate) fn nearest_euler_degrees(e: [f64; 3], reference: [f64; 3]) -> [f64; 3] {
        let near = |v: f64, r: f64| v + 360.0 * ((r - v) / 360.0).round();
        let mut best = [0.0; 3];
        let mut best_d = f64::INFINITY;
        for c in [e, [e[0] + 180.0, 180.0 - e[1], e[2] + 180.0]] {
            let v = [
                near(c[0], reference[0]),
                near(c[1], reference[1]),
                near(c[2], reference[2]),
            ];
            let d: f64 = (0..3).map(|k| (v[k] - reference[k]).powi(2)).sum();
            if d < best_d {
                best_d = d;
                best = v;
            }
        }
        best
    }

    /// The Euler angles in degrees about `axes` (the joint's order) of this rotation, the
    /// equivalent triple nearest `reference`.
    pub(crate) fn to_euler_degrees_near(self, axes: [u8; 3], reference: [f64; 3]) -> [f64; 3] {
        let rot = [(0, axes[0]), (0, axes[1]), (0, axes[2])];
        let e = self.to_euler(&rot).map(f64::to_degrees);
        Quat::nearest_euler_degrees(e, reference)
    }

    pub(crate) fn matrix(self) -> [[f64; 3]; 3] {
        let Quat { w, x, y, z } = self;
        [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - w * z),
                2.0 * (x * z + w * y),
            ],
            [
                2.0 * (x * y + w * z),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - w * x),
            ],
            [
                2.0 * (x * z - w * y),
                2.0 * (y * z + w * x),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_roundtrip_through_matrix_for_every_order() {
        let orders: [[u8; 3]; 6] = [
            [0, 1, 2],
            [0, 2, 1],
            [1, 0, 2],
            [1, 2, 0],
            [2, 0, 1],
            [2, 1, 0],
        ];
        for o in orders {
            let angles = [0.3f64, -0.7, 1.1];
            let rot: Vec<(usize, u8)> = o.iter().enumerate().map(|(i, &a)| (i, a)).collect();
            let q = rot
                .iter()
                .zip(angles)
                .fold(Quat::IDENTITY, |q, (&(_, a), r)| {
                    q.mul(Quat::axis_angle(a, r))
                });
            let e = q.to_euler(&rot);
            for (x, y) in e.iter().zip(angles) {
                assert!((x - y).abs() < 1e-9, "order {o:?}: {e:?}");
            }
        }
    }

    #[test]
    fn slerp_keeps_the_axis_and_halves_the_angle() {
        let a = Quat::axis_angle(2, 0.2);
        let b = Quat::axis_angle(2, 1.0);
        let m = a.slerp(b, 0.5);
        let e = Quat::axis_angle(2, 0.6);
        assert!((m.dot(e) - 1.0).abs() < 1e-12, "{m:?}");
        // The other sign of b is the same rotation: the same midpoint.
        let nb = Quat {
            w: -b.w,
            x: -b.x,
            y: -b.y,
            z: -b.z,
        };
        assert!((a.slerp(nb, 0.5).dot(e) - 1.0).abs() < 1e-12);
        assert_eq!(a.slerp(b, 0.0), a.normalized());
    }
}
