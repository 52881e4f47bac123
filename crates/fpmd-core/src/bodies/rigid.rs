//! The mechanics of one rigid body: unit quaternions, the principal frame of a set
//! of point masses, and the free rotation of the velocity-Verlet drift.
//!
//! The orientation `q` maps body-frame vectors to the space frame, `x = R(q) s`.
//! The body frame is the principal frame, so the inertia tensor there is the
//! diagonal `inertia`. The angular momentum `L` is kept in the space frame; the
//! angular velocity is `Ω = R (L_b / I)` with `L_b = Rᵀ L`.
//!
//! The drift's rotation is the symmetric splitting of the free rigid body into
//! rotations about the principal axes (Dullweber, Leimkuhler & McLachlan,
//! J. Chem. Phys. 107, 5840 (1997)): x(h/2) y(h/2) z(h) y(h/2) x(h/2), each the exact
//! flow of one term `L_k²/2I_k` of the kinetic energy. Each sub-rotation leaves `L`
//! unchanged in the space frame, so the drift conserves it to round-off; the energy
//! error is bounded (the splitting is symplectic and time-reversible).

/// A unit quaternion `[w, x, y, z]`.
pub type Quat = [f64; 4];

/// `a b`.
pub fn quat_mul(a: Quat, b: Quat) -> Quat {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// `q / |q|`.
pub fn normalized(q: Quat) -> Quat {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
}

/// The rotation matrix of a unit quaternion (rows).
pub fn matrix(q: Quat) -> [[f64; 3]; 3] {
    let [w, x, y, z] = q;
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

/// `M v`.
pub fn apply(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|a| m[a][0] * v[0] + m[a][1] * v[1] + m[a][2] * v[2])
}

/// `Mᵀ v`.
pub fn apply_transposed(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|a| m[0][a] * v[0] + m[1][a] * v[1] + m[2][a] * v[2])
}

/// `a × b`.
pub fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The unit quaternion of a proper rotation matrix (Shepperd's method: the largest
/// of the four squares first, for accuracy).
pub fn from_matrix(m: &[[f64; 3]; 3]) -> Quat {
    let tr = m[0][0] + m[1][1] + m[2][2];
    let q = if tr > 0.0 {
        let s = 2.0 * (1.0 + tr).sqrt();
        [
            0.25 * s,
            (m[2][1] - m[1][2]) / s,
            (m[0][2] - m[2][0]) / s,
            (m[1][0] - m[0][1]) / s,
        ]
    } else if m[0][0] > m[1][1] && m[0][0] > m[2][2] {
        let s = 2.0 * (1.0 + m[0][0] - m[1][1] - m[2][2]).sqrt();
        [
            (m[2][1] - m[1][2]) / s,
            0.25 * s,
            (m[0][1] + m[1][0]) / s,
            (m[0][2] + m[2][0]) / s,
        ]
    } else if m[1][1] > m[2][2] {
        let s = 2.0 * (1.0 + m[1][1] - m[0][0] - m[2][2]).sqrt();
        [
            (m[0][2] - m[2][0]) / s,
            (m[0][1] + m[1][0]) / s,
            0.25 * s,
            (m[1][2] + m[2][1]) / s,
        ]
    } else {
        let s = 2.0 * (1.0 + m[2][2] - m[0][0] - m[1][1]).sqrt();
        [
            (m[1][0] - m[0][1]) / s,
            (m[0][2] + m[2][0]) / s,
            (m[1][2] + m[2][1]) / s,
            0.25 * s,
        ]
    };
    normalized(q)
}

/// The eigenvalues and eigenvectors (the columns of the matrix) of a symmetric 3×3
/// matrix, by cyclic Jacobi rotations; the eigenvectors form a proper rotation.
pub fn symmetric_eigen(a: [[f64; 3]; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
    let mut a = a;
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..50 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        let scale = a[0][0].abs() + a[1][1].abs() + a[2][2].abs();
        if off <= 1e-15 * scale.max(f64::MIN_POSITIVE) {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            // A ← Jᵀ A J, V ← V J, J the rotation in the (p, q) plane.
            for k in 0..3 {
                let (akp, akq) = (a[k][p], a[k][q]);
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let (apk, aqk) = (a[p][k], a[q][k]);
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for row in v.iter_mut() {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    let det = v[0][0] * (v[1][1] * v[2][2] - v[1][2] * v[2][1]) - v[0][1] * (v[1][0] * v[2][2] - v[1][2] * v[2][0])
        + v[0][2] * (v[1][0] * v[2][1] - v[1][1] * v[2][0]);
    if det < 0.0 {
        // The first axis turned: a planar set keeps its normal as the third.
        for row in v.iter_mut() {
            row[0] = -row[0];
        }
    }
    ([a[0][0], a[1][1], a[2][2]], v)
}

/// The principal frame of point masses `masses` at `points`, each with its own
/// moment of inertia `spin_inertia` about its centre: the centre of mass, the
/// principal moments and the orientation of the principal axes (columns of the
/// rotation from the principal frame to the space frame, as a quaternion).
pub struct Principal {
    /// The centre of mass.
    pub centre: [f64; 3],
    /// The total mass.
    pub mass: f64,
    /// The principal moments.
    pub inertia: [f64; 3],
    /// The orientation of the principal frame.
    pub orientation: Quat,
}

/// [`Principal`] of a set of point masses.
pub fn principal(points: &[[f64; 3]], masses: &[f64], spin_inertia: &[f64]) -> Principal {
    let mass: f64 = masses.iter().sum();
    let mut centre = [0.0; 3];
    for (p, &m) in points.iter().zip(masses) {
        for a in 0..3 {
            centre[a] += m * p[a];
        }
    }
    for c in centre.iter_mut() {
        *c /= mass;
    }
    let mut t = [[0.0; 3]; 3];
    for ((p, &m), &i) in points.iter().zip(masses).zip(spin_inertia) {
        let s: [f64; 3] = std::array::from_fn(|a| p[a] - centre[a]);
        let s2 = s[0] * s[0] + s[1] * s[1] + s[2] * s[2];
        for a in 0..3 {
            for b in 0..3 {
                t[a][b] += m * (if a == b { s2 } else { 0.0 } - s[a] * s[b]);
            }
            t[a][a] += i;
        }
    }
    let (inertia, axes) = symmetric_eigen(t);
    Principal {
        centre,
        mass,
        inertia,
        orientation: from_matrix(&axes),
    }
}

/// The orientation and body-frame angular momentum after a rotation by `angle`
/// about body axis `k` (the exact flow of `L_k²/2I_k` over the time `angle I_k/L_k`).
fn rotate_about(q: Quat, lb: [f64; 3], k: usize, angle: f64) -> (Quat, [f64; 3]) {
    let (s, c) = (0.5 * angle).sin_cos();
    let mut r = [c, 0.0, 0.0, 0.0];
    r[1 + k] = s;
    // The body frame turns by +angle, so a fixed space vector turns by −angle in it.
    let (i, j) = ((k + 1) % 3, (k + 2) % 3);
    let (sa, ca) = angle.sin_cos();
    let mut out = lb;
    out[i] = ca * lb[i] + sa * lb[j];
    out[j] = -sa * lb[i] + ca * lb[j];
    (quat_mul(q, r), out)
}

/// The orientation after a free rotation over `h` with the space-frame angular
/// momentum `l` and principal moments `inertia` (module docs); `l` itself is
/// unchanged by a free rotation. A zero moment (a flat body about its normal in 2D,
/// a line of points) does not turn about its axis.
pub fn free_rotation(q: Quat, l: [f64; 3], inertia: [f64; 3], h: f64) -> Quat {
    let m = matrix(q);
    let mut lb = apply_transposed(&m, l);
    let mut q = q;
    let omega = |lb: &[f64; 3], k: usize| if inertia[k] > 0.0 { lb[k] / inertia[k] } else { 0.0 };
    for (k, f) in [(0, 0.5), (1, 0.5), (2, 1.0), (1, 0.5), (0, 0.5)] {
        let w = omega(&lb, k);
        if w != 0.0 {
            (q, lb) = rotate_about(q, lb, k, w * f * h);
        }
    }
    normalized(q)
}

/// The space-frame angular velocity of orientation `q`, angular momentum `l`.
pub fn angular_velocity(q: Quat, l: [f64; 3], inertia: [f64; 3]) -> [f64; 3] {
    let m = matrix(q);
    let lb = apply_transposed(&m, l);
    let wb: [f64; 3] = std::array::from_fn(|k| if inertia[k] > 0.0 { lb[k] / inertia[k] } else { 0.0 });
    apply(&m, wb)
}

/// The space-frame angular momentum of orientation `q`, angular velocity `omega`.
pub fn angular_momentum(q: Quat, omega: [f64; 3], inertia: [f64; 3]) -> [f64; 3] {
    let m = matrix(q);
    let wb = apply_transposed(&m, omega);
    apply(&m, std::array::from_fn(|k| inertia[k] * wb[k]))
}

/// The rotational kinetic energy `½ L · Ω`.
pub fn rotational_energy(q: Quat, l: [f64; 3], inertia: [f64; 3]) -> f64 {
    let w = angular_velocity(q, l, inertia);
    0.5 * (l[0] * w[0] + l[1] * w[1] + l[2] * w[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
    }

    #[test]
    fn matrix_and_quaternion_agree() {
        let q = normalized([0.3, -0.5, 0.7, 0.2]);
        let m = matrix(q);
        let back = from_matrix(&m);
        let same = (0..4).all(|k| close(back[k], q[k], 1e-14)) || (0..4).all(|k| close(back[k], -q[k], 1e-14));
        assert!(same, "{q:?} {back:?}");
        // R(ab) = R(a) R(b).
        let p = normalized([0.1, 0.9, -0.2, 0.4]);
        let v = [0.3, -1.2, 2.0];
        let lhs = apply(&matrix(quat_mul(q, p)), v);
        let rhs = apply(&matrix(q), apply(&matrix(p), v));
        assert!((0..3).all(|a| close(lhs[a], rhs[a], 1e-14)));
    }

    #[test]
    fn eigen_decomposition_diagonalises() {
        let a = [[4.0, 1.0, -0.5], [1.0, 3.0, 0.25], [-0.5, 0.25, 2.0]];
        let (e, v) = symmetric_eigen(a);
        for k in 0..3 {
            let col = [v[0][k], v[1][k], v[2][k]];
            let av = apply(&a, col);
            assert!((0..3).all(|i| close(av[i], e[k] * col[i], 1e-13)), "{k}");
        }
    }

    /// A free asymmetric top: the drift keeps L in the space frame exactly and the
    /// kinetic energy to the splitting's bounded error, which shrinks as h².
    #[test]
    fn free_rotation_conserves_angular_momentum_and_energy() {
        let inertia = [1.0, 2.0, 3.5];
        let l = [0.4, 1.7, -0.9];
        let q0 = normalized([1.0, 0.2, -0.3, 0.1]);
        let e0 = rotational_energy(q0, l, inertia);
        let drift = |h: f64, steps: usize| {
            let mut q = q0;
            let mut worst: f64 = 0.0;
            for _ in 0..steps {
                q = free_rotation(q, l, inertia, h);
                worst = worst.max((rotational_energy(q, l, inertia) - e0).abs() / e0);
            }
            worst
        };
        let coarse = drift(0.02, 5000);
        let fine = drift(0.01, 10000);
        assert!(coarse < 1e-3, "{coarse}");
        assert!(fine < 0.3 * coarse, "{fine} {coarse}");
    }

    #[test]
    fn principal_frame_of_a_rod_has_its_long_axis_free() {
        let points = [[1.0, 1.0, 1.0], [2.0, 2.0, 2.0], [3.0, 3.0, 3.0]];
        let p = principal(&points, &[1.0; 3], &[0.0; 3]);
        assert!(close(p.centre[0], 2.0, 1e-15));
        let smallest = p.inertia.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(smallest.abs() < 1e-12, "{:?}", p.inertia);
        // The body-frame offsets of the points are the principal coordinates.
        let m = matrix(p.orientation);
        let s = apply_transposed(&m, [1.0, 1.0, 1.0]);
        let k = p.inertia.iter().position(|&i| i.abs() < 1e-12).unwrap();
        assert!(close(s[k].abs(), 3f64.sqrt(), 1e-12), "{s:?}");
    }
}
