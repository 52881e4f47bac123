//! The shape of a wall: its signed distance (docs/model.md §9).
//!
//! Each shape gives `depth(x)`, the signed distance from its surface, positive inside
//! the solid and negative in the fluid; the point where a straight path from the fluid
//! into the solid crosses the surface; and the solid's region, for the frozen
//! particles. A new shape is a new variant with these three.

/// A wall's shape. Coordinates are `[x, y, z]` (z = 0 in 2D).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// A plane normal to `axis` at `position`: the solid lies below it (`upper =
    /// false`, x_axis < position) or above it (`upper = true`, x_axis > position).
    Plane {
        /// The normal axis (0, 1, 2).
        axis: usize,
        /// Whether the solid is on the side of larger coordinates.
        upper: bool,
        /// The coordinate of the surface along `axis`.
        position: f64,
    },
    /// A cylinder along `axis` (3D): the fluid fills the inside, the solid is outside
    /// the radius.
    Cylinder {
        /// The axis of the cylinder (0, 1, 2).
        axis: usize,
        /// The centre's coordinates along the two other axes, in increasing order.
        center: [f64; 2],
        /// The radius of the surface.
        radius: f64,
    },
}

/// The two axes other than `axis`, in increasing order.
pub fn across(axis: usize) -> [usize; 2] {
    match axis {
        0 => [1, 2],
        1 => [0, 2],
        _ => [0, 1],
    }
}

impl Shape {
    /// The signed distance of `x` from the surface: > 0 inside the solid.
    #[inline(always)]
    pub fn depth(&self, x: [f64; 3]) -> f64 {
        match *self {
            Shape::Plane { axis, upper, position } => {
                if upper {
                    x[axis] - position
                } else {
                    position - x[axis]
                }
            }
            Shape::Cylinder { axis, center, radius } => {
                let [a, b] = across(axis);
                let (dx, dy) = (x[a] - center[0], x[b] - center[1]);
                (dx * dx + dy * dy).sqrt() - radius
            }
        }
    }

    /// The unit normal at `x`, pointing into the solid (the gradient of the depth).
    pub fn normal(&self, x: [f64; 3]) -> [f64; 3] {
        let mut n = [0.0; 3];
        match *self {
            Shape::Plane { axis, upper, .. } => n[axis] = if upper { 1.0 } else { -1.0 },
            Shape::Cylinder { axis, center, .. } => {
                let [a, b] = across(axis);
                let (dx, dy) = (x[a] - center[0], x[b] - center[1]);
                let r = (dx * dx + dy * dy).sqrt();
                if r > 0.0 {
                    n[a] = dx / r;
                    n[b] = dy / r;
                } else {
                    n[a] = 1.0;
                }
            }
        }
        n
    }

    /// The fraction s ∈ [0, 1] of the path from `a` (in the fluid) to `b` (in the
    /// solid) at which it crosses the surface; 0 when `a` is not in the fluid.
    pub fn crossing(&self, a: [f64; 3], b: [f64; 3]) -> f64 {
        let (da, db) = (self.depth(a), self.depth(b));
        if da >= 0.0 || db <= da {
            return 0.0;
        }
        let s = match *self {
            Shape::Plane { .. } => da / (da - db),
            Shape::Cylinder { axis, center, radius } => {
                // |p + s d|² = R² in the cross-section, the root in [0, 1].
                let [i, j] = across(axis);
                let (px, py) = (a[i] - center[0], a[j] - center[1]);
                let (dx, dy) = (b[i] - a[i], b[j] - a[j]);
                let qa = dx * dx + dy * dy;
                let qb = 2.0 * (px * dx + py * dy);
                let qc = px * px + py * py - radius * radius;
                let disc = (qb * qb - 4.0 * qa * qc).max(0.0);
                if qa > 0.0 {
                    (-qb + disc.sqrt()) / (2.0 * qa)
                } else {
                    0.0
                }
            }
        };
        s.clamp(0.0, 1.0)
    }

    /// The axis normal to the surface of a plane, or the axis of a cylinder.
    pub fn axis(&self) -> usize {
        match *self {
            Shape::Plane { axis, .. } | Shape::Cylinder { axis, .. } => axis,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_and_crossing() {
        let p = Shape::Plane {
            axis: 1,
            upper: false,
            position: 0.0,
        };
        assert_eq!(p.depth([0.0, -0.5, 0.0]), 0.5);
        assert_eq!(p.crossing([0.0, 0.5, 0.0], [0.0, -1.5, 0.0]), 0.25);
        let c = Shape::Cylinder {
            axis: 2,
            center: [0.0, 0.0],
            radius: 2.0,
        };
        assert_eq!(c.depth([3.0, 0.0, 7.0]), 1.0);
        let s = c.crossing([1.0, 0.0, 0.0], [3.0, 0.0, 0.0]);
        assert!((s - 0.5).abs() < 1e-15);
        assert_eq!(c.normal([0.0, -3.0, 1.0]), [0.0, -1.0, 0.0]);
    }
}
