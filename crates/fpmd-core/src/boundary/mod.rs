//! Boundaries: the box and what happens at its faces (docs/model.md §1). Each axis is
//! periodic or open; [`lees_edwards`] adds simple shear through the y faces of a
//! periodic box. A boundary that acts by forces, a wall ([`crate::walls`]), is a force
//! term beside the box, which still says which axes wrap.
//!
//! Every piece of the code that crosses a face asks the box: the minimum image of a
//! pair and the velocity shift of an image across a sheared face
//! ([`SimBox::minimum_image_sheared`]), the wrap of a particle that leaves
//! ([`SimBox::wrap_sheared`]), and the displacement of the images that the cell list
//! and the ranks' ghosts carry ([`SimBox::shear_offset`]).

pub mod lees_edwards;

use crate::math::Dim;

/// An orthorhombic box, periodic or open along each axis, optionally sheared by
/// Lees–Edwards boundaries ([`lees_edwards`]). x and y must both be periodic under
/// shear.
#[derive(Clone, Debug, PartialEq)]
pub struct SimBox<D: Dim> {
    /// Edge lengths. Along an open axis this is the region the particles start in
    /// (and the volume used for the pressure), not a wall.
    pub lengths: D::Vector,
    /// Whether each axis (of the first D) is periodic.
    pub periodic: [bool; 3],
    /// The Lees–Edwards shear rate γ̇ (0: no shear).
    pub shear_rate: f64,
    /// The current image displacement δ ∈ [0, L_x) of the Lees–Edwards boundary.
    pub shear_offset: f64,
    /// The time and the displacement the displacement is counted from (`(0, 0)`
    /// unless the shear rate changed during the run).
    pub(crate) shear_origin: (f64, f64),
}

impl<D: Dim> SimBox<D> {
    /// A box of the given lengths, periodic along the axes where `periodic` is true.
    pub fn new(lengths: D::Vector, periodic: [bool; 3]) -> Self {
        SimBox {
            lengths,
            periodic,
            shear_rate: 0.0,
            shear_offset: 0.0,
            shear_origin: (0.0, 0.0),
        }
    }

    /// The volume (area in 2D).
    pub fn volume(&self) -> f64 {
        (0..D::D).map(|k| self.lengths[k]).product()
    }

    /// Whether the box is open along every axis (angular momentum is conserved).
    pub fn is_open(&self) -> bool {
        (0..D::D).all(|k| !self.periodic[k])
    }

    /// The minimum-image separation of two positions inside the box (so that each
    /// component of `d` is within (-L, L)). Exactly antisymmetric:
    /// `minimum_image(-d) == -minimum_image(d)` bitwise. With shear, see
    /// [`SimBox::minimum_image_sheared`], which also gives the velocity shift.
    ///
    /// A compare-and-shift rather than `d - L round(d/L)`: `f64::round` is a library
    /// call on baseline x86-64, and this function runs for every pair.
    #[inline(always)]
    pub fn minimum_image(&self, d: D::Vector) -> D::Vector {
        self.minimum_image_sheared(d).0
    }

    /// The minimum image of `d = x_i - x_j` and the number of times (−1, 0, 1) the
    /// image of j was taken across the sheared y boundary upward: the pair's relative
    /// velocity is then `v_i - v_j - crossings · γ̇ L_y x̂`.
    #[inline(always)]
    pub fn minimum_image_sheared(&self, mut d: D::Vector) -> (D::Vector, i32) {
        let crossings = self.shear_image(&mut d);
        for k in 0..D::D {
            if self.periodic[k] {
                let l = self.lengths[k];
                // Two passes along x: the shear displacement can add up to one L_x.
                for _ in 0..if k == 0 && crossings != 0 { 2 } else { 1 } {
                    if d[k] > 0.5 * l {
                        d[k] -= l;
                    } else if d[k] < -0.5 * l {
                        d[k] += l;
                    }
                }
            }
        }
        (d, crossings)
    }

    /// Wrap a position into [0, L) along periodic axes; returns the image shifts made.
    /// Without shear only (the velocity does not change); see [`SimBox::wrap_sheared`].
    #[inline(always)]
    pub fn wrap(&self, x: &mut D::Vector, image: &mut [i32; 3]) {
        for k in 0..D::D {
            if self.periodic[k] {
                let l = self.lengths[k];
                if x[k] < 0.0 || x[k] >= l {
                    let s = (x[k] / l).floor();
                    x[k] -= s * l;
                    if x[k] >= l {
                        // x was a tiny negative number: x + l rounds to l.
                        x[k] = 0.0;
                    }
                    image[k] += s as i32;
                }
            }
        }
    }

    /// Wrap a position into the box, applying the Lees–Edwards jump of x and v_x when
    /// it crosses the sheared y boundary.
    #[inline(always)]
    pub fn wrap_sheared(&self, x: &mut D::Vector, v: &mut D::Vector, image: &mut [i32; 3]) {
        self.shear_jump(x, v);
        self.wrap(x, image);
    }
}
