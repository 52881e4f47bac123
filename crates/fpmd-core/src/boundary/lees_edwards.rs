//! Lees–Edwards boundaries (Lees & Edwards, J. Phys. C 5, 1921 (1972)): simple shear
//! `v_x = γ̇ y` with flow along x and gradient along y (docs/model.md §1).
//!
//! The periodic images above the box (y + L_y) are displaced along x by
//! `δ(t) = γ̇ L_y t (mod L_x)` and move at `+γ̇ L_y` along x; those below by the
//! opposite. So a particle that leaves through the top re-enters at the bottom shifted
//! by `-δ` in x with `-γ̇ L_y` added to v_x ([`SimBox::wrap_sheared`]), and a pair
//! that straddles the y boundary sees the image's position and velocity, both shifted
//! ([`SimBox::minimum_image_sheared`]). The rest of the code reads the shear through
//! these and through `shear_offset` (the cell list's and the ghosts' images).

use super::SimBox;
use crate::math::Dim;

impl<D: Dim> SimBox<D> {
    /// This box with Lees–Edwards shear at rate `shear_rate` (flow x, gradient y).
    pub fn sheared(mut self, shear_rate: f64) -> Self {
        self.shear_rate = shear_rate;
        self
    }

    /// Whether Lees–Edwards shear is on.
    #[inline(always)]
    pub fn is_sheared(&self) -> bool {
        self.shear_rate != 0.0
    }

    /// Count the displacement from `offset` at time `time` (after a change of the shear
    /// rate: the boundary moves on from where it was).
    pub fn set_shear_origin(&mut self, time: f64, offset: f64) {
        self.shear_origin = (time, offset);
    }

    /// Set the Lees–Edwards displacement for time `t`: `δ = γ̇ L_y t (mod L_x)`, or
    /// `δ = δ₀ + γ̇ L_y (t − t₀)` from the origin of [`SimBox::set_shear_origin`].
    pub fn set_shear_time(&mut self, t: f64) {
        if self.is_sheared() {
            let (lx, ly) = (self.lengths[0], self.lengths[1]);
            let (t0, d0) = self.shear_origin;
            let moved = if t0 == 0.0 && d0 == 0.0 {
                self.shear_rate * ly * t
            } else {
                d0 + self.shear_rate * ly * (t - t0)
            };
            self.shear_offset = moved.rem_euclid(lx);
            if self.shear_offset >= lx {
                self.shear_offset = 0.0;
            }
        }
    }

    /// The velocity of the image box above, relative to the box: `γ̇ L_y` along x.
    #[inline(always)]
    pub fn shear_velocity(&self) -> f64 {
        self.shear_rate * self.lengths[1]
    }

    /// The imposed streaming velocity `γ̇ (y - L_y/2)` along x at height y (zero total
    /// momentum for a uniform fluid).
    #[inline(always)]
    pub fn streaming_velocity(&self, y: f64) -> f64 {
        self.shear_rate * (y - 0.5 * self.lengths[1])
    }

    /// Take `d = x_i - x_j` to j's image across the sheared y boundary when the pair
    /// straddles it; the crossings (−1, 0, 1) as in [`SimBox::minimum_image_sheared`].
    #[inline(always)]
    pub(crate) fn shear_image(&self, d: &mut D::Vector) -> i32 {
        let mut crossings = 0;
        if self.is_sheared() {
            let ly = self.lengths[1];
            if d[1] > 0.5 * ly {
                // j's image above: x_j + δ, y_j + L_y.
                d[1] -= ly;
                d[0] -= self.shear_offset;
                crossings = 1;
            } else if d[1] < -0.5 * ly {
                d[1] += ly;
                d[0] += self.shear_offset;
                crossings = -1;
            }
        }
        crossings
    }

    /// The Lees–Edwards jump of x and v_x of a particle that has left through a y face
    /// (before its wrap into the box).
    #[inline(always)]
    pub(crate) fn shear_jump(&self, x: &mut D::Vector, v: &mut D::Vector) {
        if self.is_sheared() {
            let ly = self.lengths[1];
            if x[1] < 0.0 || x[1] >= ly {
                let s = (x[1] / ly).floor();
                // Leaving through the top (s = 1) re-enters shifted by -δ, -γ̇ L_y.
                x[0] -= s * self.shear_offset;
                v[0] -= s * self.shear_velocity();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Vect, D2, D3};

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    /// Lees–Edwards known answers: a 10 × 8 box sheared at γ̇ = 0.5, so the image
    /// box above moves at γ̇ L_y = 4 and is displaced by δ = 4 t (mod 10).
    #[test]
    fn lees_edwards_images_positions_and_velocities() {
        let mut b = SimBox::<D2>::new(Vect([10.0, 8.0]), [true; 3]).sheared(0.5);
        assert_eq!(b.shear_velocity(), 4.0);
        for (t, delta) in [(0.0, 0.0), (0.5, 2.0), (3.0, 2.0), (4.5, 8.0), (7.25, 9.0)] {
            b.set_shear_time(t);
            assert!(close(b.shear_offset, delta), "t = {t}: δ = {}", b.shear_offset);
            // i near the top, j near the bottom: j's image above is at
            // (x_j + δ mod 10, y_j + 8) with velocity v_j + 4 x̂.
            let (xi, xj) = (Vect([1.0, 7.8]), Vect([9.5, 0.3]));
            let (d, crossings) = b.minimum_image_sheared(xi - xj);
            assert_eq!(crossings, 1);
            let mut want_x = 1.0 - (9.5 + delta);
            while want_x < -5.0 {
                want_x += 10.0;
            }
            assert!(close(d[0], want_x) && close(d[1], -0.5), "t = {t}: {d:?}");
            // Seen from j, the image of i is below, with the opposite shift.
            let (d2, c2) = b.minimum_image_sheared(xj - xi);
            assert_eq!(c2, -1);
            assert!(close(d2[0], -d[0]) && close(d2[1], -d[1]));
            // A particle leaving through the top re-enters at the bottom, moved back
            // by δ along x and slowed by 4 along x; through the bottom the opposite.
            let (mut x, mut v, mut image) = (Vect([1.0, 8.1]), Vect([0.3, 1.0]), [0; 3]);
            b.wrap_sheared(&mut x, &mut v, &mut image);
            assert!(close(x[1], 0.1) && close(v[0], 0.3 - 4.0) && close(v[1], 1.0));
            assert!(close(x[0], (1.0 - delta).rem_euclid(10.0)), "t = {t}: x = {}", x[0]);
            assert_eq!(image[1], 1);
            let (mut x, mut v, mut image) = (Vect([1.0, -0.1]), Vect([0.3, -1.0]), [0; 3]);
            b.wrap_sheared(&mut x, &mut v, &mut image);
            assert!(close(x[1], 7.9) && close(v[0], 4.3));
            assert!(close(x[0], (1.0 + delta).rem_euclid(10.0)));
            assert_eq!(image[1], -1);
        }
        // Pairs that do not straddle the boundary are unaffected by the shear.
        b.set_shear_time(0.5);
        let (d, c) = b.minimum_image_sheared(Vect([9.6, 1.0]) - Vect([0.2, 2.0]));
        assert_eq!(c, 0);
        assert!(close(d[0], -0.6) && close(d[1], -1.0));
    }

    #[test]
    fn lees_edwards_in_3d_leaves_z_alone() {
        let mut b = SimBox::<D3>::new(Vect([10.0, 8.0, 6.0]), [true; 3]).sheared(-0.25);
        b.set_shear_time(1.0);
        // δ = -2 (mod 10) = 8.
        assert!(close(b.shear_offset, 8.0));
        let (d, c) = b.minimum_image_sheared(Vect([5.0, 0.2, 5.9]) - Vect([5.5, 7.9, 0.1]));
        assert_eq!(c, -1);
        // j's image below: (5.5 - 8, 7.9 - 8, 0.1 + 6).
        assert!(close(d[0], 5.0 - (5.5 - 8.0)) || close(d[0], 5.0 - (5.5 - 8.0) - 10.0));
        assert!(close(d[1], 0.3) && close(d[2], -0.2));
    }
}
