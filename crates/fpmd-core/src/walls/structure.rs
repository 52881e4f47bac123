//! Frozen particles with the fluid's own structure (docs/model.md §9).
//!
//! A solid made of frozen particles at uniformly random positions is an ideal gas: the
//! fluid next to it feels a rough surface with holes and clusters that no fluid
//! configuration has, and layers against it. Frozen particles cut from an equilibrated
//! configuration of the fluid have the fluid's pair structure g(r) instead, so that a
//! fluid particle at the surface meets, on the solid's side, the neighbours it would
//! have in the bulk.
//!
//! [`crate::equilibrate::equilibrated_block`] runs a short simulation of one type's own
//! fluid (its self pair, with the same friction and noise, dpd-vv) in a periodic block
//! and returns the final positions; [`fill_region`] and its three uses ([`fill_slab`],
//! [`fill_shell`], [`fill_ball`]) tile all space with copies of the periodic block and
//! keep the points of a region. Tiling a periodic block leaves no seam: every point
//! sees, across a tile's face, the periodic image it had in the block's run. Along an
//! axis of the box that is periodic, the block's length must divide the box length
//! (see [`block_lengths`]), so that the tiles are periodic with the box.

/// The shortest edge [`block_lengths`] gives a block, in cutoffs: the block's run then
/// has at least four cells along each axis, and a particle never meets its own image.
pub const BLOCK_EDGE: f64 = 4.0;

/// The edges of a block for a box of `box_lengths` (the first `dim` of them): along a
/// periodic axis (`periodic[a]`), the box length divided by the largest whole number
/// that leaves an edge of at least [`BLOCK_EDGE`] cutoffs (the box length itself when
/// the box is shorter), so that the tiles repeat with the box; along an open axis,
/// [`BLOCK_EDGE`] cutoffs. The third edge of a 2D block is 1 (unused).
pub fn block_lengths(box_lengths: [f64; 3], periodic: [bool; 3], cutoff: f64, dim: usize) -> [f64; 3] {
    std::array::from_fn(|a| {
        if a >= dim {
            1.0
        } else if periodic[a] {
            let n = (box_lengths[a] / (BLOCK_EDGE * cutoff)).floor().max(1.0);
            box_lengths[a] / n
        } else {
            BLOCK_EDGE * cutoff
        }
    })
}

/// The points of the periodic `block` (edges `block_lengths`, its points in
/// `[0, block_lengths)`) tiled over all space, anchored at the origin (the tile
/// `k` is the block shifted by `k · block_lengths`), that lie in the box
/// `[lower, upper)` of the first `dim` axes and for which `keep` is true. In a fixed
/// order: tile by tile, the block's order within each.
pub fn fill_region(
    block: &[[f64; 3]],
    block_lengths: [f64; 3],
    lower: [f64; 3],
    upper: [f64; 3],
    dim: usize,
    keep: impl Fn([f64; 3]) -> bool,
) -> Vec<[f64; 3]> {
    let mut first = [0i64; 3];
    let mut last = [0i64; 3];
    for a in 0..dim {
        first[a] = (lower[a] / block_lengths[a]).floor() as i64;
        last[a] = (upper[a] / block_lengths[a]).ceil() as i64;
    }
    let mut out = vec![];
    for kz in first[2]..=last[2] {
        for ky in first[1]..=last[1] {
            for kx in first[0]..=last[0] {
                let k = [kx, ky, kz];
                for p in block {
                    let mut x = [0.0; 3];
                    let mut inside = true;
                    for a in 0..dim {
                        x[a] = p[a] + k[a] as f64 * block_lengths[a];
                        inside &= x[a] >= lower[a] && x[a] < upper[a];
                    }
                    if inside && keep(x) {
                        out.push(x);
                    }
                }
            }
        }
    }
    out
}

/// `block` shifted by `shift` and wrapped back into `[0, block_lengths)` (the first
/// `dim` axes): the same periodic block, cut at another place.
pub fn shifted(block: &[[f64; 3]], block_lengths: [f64; 3], shift: [f64; 3], dim: usize) -> Vec<[f64; 3]> {
    block
        .iter()
        .map(|p| {
            std::array::from_fn(|a| {
                if a < dim {
                    let x = (p[a] + shift[a]).rem_euclid(block_lengths[a]);
                    // rem_euclid may round up to the length itself.
                    if x >= block_lengths[a] {
                        0.0
                    } else {
                        x
                    }
                } else {
                    p[a]
                }
            })
        })
        .collect()
}

/// Of the `fills` (the same solid cut from a block at different shifts), the index of
/// the one whose points next to the surface are closest to the mean density: the
/// least `Σ (N_k − n V_k)² / (n V_k)` over `layers` layers of equal depth `width` from
/// the surface (`depth(x)` ≥ 0 in the solid), N_k the points of layer k and
/// `volume(d₁, d₂)` the volume of the solid between depths d₁ and d₂. The first of
/// equals on a tie.
///
/// A block of a few hundred particles is one sample of the fluid: the number of its
/// particles in a layer a quarter of a cutoff deep under a face of a few tens of r_c²
/// fluctuates by 10–20 %, and the fluid next to the wall follows the solid's layer
/// there. Of several cuts of the same equilibrated block, the one with the mean density
/// next to the surface is a typical sample there.
pub fn most_even(
    fills: &[Vec<[f64; 3]>],
    number_density: f64,
    (layers, width): (usize, f64),
    depth: impl Fn([f64; 3]) -> f64,
    volume: impl Fn(f64, f64) -> f64,
) -> usize {
    let mut best = (f64::INFINITY, 0);
    for (k, fill) in fills.iter().enumerate() {
        let mut counts = vec![0.0; layers];
        for &x in fill {
            let l = (depth(x) / width).floor();
            if l >= 0.0 && (l as usize) < layers {
                counts[l as usize] += 1.0;
            }
        }
        let chi2: f64 = (0..layers)
            .map(|l| {
                let e = number_density * volume(l as f64 * width, (l + 1) as f64 * width);
                (counts[l] - e) * (counts[l] - e) / e
            })
            .sum();
        if chi2 < best.0 {
            best = (chi2, k);
        }
    }
    best.1
}

/// The slab of `thickness` beyond the plane normal to `axis` at `position`, on the
/// side of larger coordinates if `upper`, of smaller ones if not, spanning
/// `[0, box_lengths)` along the other axes: the points of `block` tiled as in
/// [`fill_region`].
pub fn fill_slab(
    block: &[[f64; 3]],
    block_lengths: [f64; 3],
    (axis, upper, position): (usize, bool, f64),
    thickness: f64,
    box_lengths: [f64; 3],
    dim: usize,
) -> Vec<[f64; 3]> {
    let mut lower = [0.0; 3];
    let mut top = box_lengths;
    if upper {
        lower[axis] = position;
        top[axis] = position + thickness;
    } else {
        lower[axis] = position - thickness;
        top[axis] = position;
    }
    fill_region(block, block_lengths, lower, top, dim, |_| true)
}

/// The cylindrical shell `radius ≤ r < radius + thickness` around the line along
/// `axis` through `center` (its coordinates on the two other axes, in increasing
/// order), over `[0, length)` along the axis (3D): the points of `block` tiled as in
/// [`fill_region`].
pub fn fill_shell(
    block: &[[f64; 3]],
    block_lengths: [f64; 3],
    (axis, center, radius): (usize, [f64; 2], f64),
    thickness: f64,
    length: f64,
) -> Vec<[f64; 3]> {
    let [a, b] = super::shape::across(axis);
    let outer = radius + thickness;
    let mut lower = [0.0; 3];
    let mut upper = [0.0; 3];
    lower[a] = center[0] - outer;
    upper[a] = center[0] + outer;
    lower[b] = center[1] - outer;
    upper[b] = center[1] + outer;
    upper[axis] = length;
    fill_region(block, block_lengths, lower, upper, 3, |x| {
        let (dx, dy) = (x[a] - center[0], x[b] - center[1]);
        let r2 = dx * dx + dy * dy;
        r2 >= radius * radius && r2 < outer * outer
    })
}

/// The points of `block` (edges `block_lengths`) tiled over space as in
/// [`fill_region`] that lie within `radius` of `centre` (a disc in 2D, `dim` = 2):
/// a ball of frozen fluid, e.g. the particles of a rigid body. The positions are
/// absolute (subtract `centre` for the body frame).
///
/// ```
/// use fpmd_core::walls::structure::fill_ball;
/// // A simple cubic "block" of one point per unit cell: the ball of radius 1.5 about
/// // a lattice point holds the 7 points within 1 and the 12 at √2 (not the 8 at √3).
/// let ball = fill_ball(&[[0.0; 3]], [1.0; 3], [5.0, 5.0, 5.0], 1.5, 3);
/// assert_eq!(ball.len(), 19);
/// ```
pub fn fill_ball(
    block: &[[f64; 3]],
    block_lengths: [f64; 3],
    centre: [f64; 3],
    radius: f64,
    dim: usize,
) -> Vec<[f64; 3]> {
    let lower = std::array::from_fn(|a| centre[a] - radius);
    let upper = std::array::from_fn(|a| centre[a] + radius);
    fill_region(block, block_lengths, lower, upper, dim, |x| {
        (0..dim).map(|a| (x[a] - centre[a]) * (x[a] - centre[a])).sum::<f64>() <= radius * radius
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::equilibrate::equilibrated_block;
    use crate::model::{Conservative, Dissipation, Model, ModelSpec, PairSpec, ParticleType, Weight};

    fn dpd(dimension: usize) -> Model {
        let pair = PairSpec {
            types: (0, 0),
            cutoff: 1.0,
            conservative: Conservative::Dpd { a: 25.0 },
            dissipation: Dissipation::Friction {
                gamma_par: 4.5,
                gamma_perp: 0.0,
                weight_par: Weight::Power { s: 2.0 },
                weight_perp: Weight::Power { s: 2.0 },
            },
        };
        Model::new(&ModelSpec {
            dimension,
            kt: 1.0,
            number_density: 3.0,
            types: vec![ParticleType {
                name: "fluid".into(),
                mass: 1.0,
                inertia: None,
            }],
            pairs: vec![pair],
        })
        .unwrap()
    }

    /// The fraction of pairs of `points` (periodic in `l`) closer than `r`.
    fn close_pairs(points: &[[f64; 3]], l: [f64; 3], r: f64) -> f64 {
        let mut close = 0usize;
        for (i, p) in points.iter().enumerate() {
            for q in &points[..i] {
                let d2: f64 = (0..3)
                    .map(|a| {
                        let d = p[a] - q[a];
                        let d = d - l[a] * (d / l[a]).round();
                        d * d
                    })
                    .sum();
                close += (d2 < r * r) as usize;
            }
        }
        close as f64
    }

    #[test]
    fn the_block_has_the_fluids_structure_not_an_ideal_gas() {
        // Groot–Warren DPD at ρ = 3 has a correlation hole: fewer close pairs than an
        // ideal gas, whose expected number within r = 0.3 of each other is
        // N(N−1)/2 · (4π/3) r³ / V.
        let l = [5.0, 5.0, 5.0];
        let block = equilibrated_block(&dpd(3), 0, 3.0, l, 11, 0.02).unwrap();
        let n = block.len() as f64;
        assert_eq!(block.len(), 375);
        let r: f64 = 0.3;
        let ideal = 0.5 * n * (n - 1.0) * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3) / 125.0;
        let close = close_pairs(&block, l, r);
        // Ideal ≈ 79 ± 9 pairs; the fluid's g(r < 0.3) is about 0.45.
        assert!(close < 0.7 * ideal, "{close} close pairs, an ideal gas has {ideal:.0}");
    }

    #[test]
    fn the_same_seed_gives_the_same_block_on_any_threads() {
        let run = |threads: usize, seed: u64| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| equilibrated_block(&dpd(2), 0, 3.0, [6.0, 5.0, 0.0], seed, 0.02).unwrap())
        };
        let one = run(1, 3);
        assert_eq!(one.len(), 90);
        assert!(one.iter().all(|p| p[2] == 0.0));
        assert_eq!(one, run(3, 3));
        assert_ne!(one, run(1, 4));
    }

    #[test]
    fn tiles_cover_a_region_once_at_the_blocks_density() {
        // A block of 50 points, tiled over a slab whose lateral edges are whole
        // multiples of the block's: every point once per tile.
        let bl = [2.0, 2.5, 1.0];
        let block: Vec<[f64; 3]> = (0..50)
            .map(|k| [(k % 5) as f64 * 0.4, (k / 5) as f64 * 0.25, 0.5])
            .collect();
        let slab = fill_slab(&block, bl, (1, false, 0.0), 1.0, [6.0, 10.0, 3.0], 3);
        // Three tiles along x, three along z, and the slab y ∈ [−1, 0) holds 40% of
        // a tile along y (10 rows of 0.25, of which y ∈ [1.5, 2.5) shifted by −2.5).
        assert_eq!(slab.len(), 3 * 3 * 20);
        assert!(slab.iter().all(|p| p[1] >= -1.0 && p[1] < 0.0));
        let lengths = block_lengths([10.0, 6.0, 17.0], [true, false, true], 1.0, 3);
        assert_eq!(lengths, [5.0, 4.0, 17.0 / 4.0]);
        let shell = fill_shell(&block, bl, (0, [3.0, 3.0], 2.0), 1.0, 4.0);
        assert!(shell.iter().all(|p| {
            let r = ((p[1] - 3.0).powi(2) + (p[2] - 3.0).powi(2)).sqrt();
            (2.0..3.0).contains(&r) && (0.0..4.0).contains(&p[0])
        }));
        let disc = fill_ball(&[[0.5, 0.5, 0.0]], [1.0, 1.0, 1.0], [0.0, 0.0, 0.0], 1.0, 2);
        assert_eq!(disc.len(), 4);
    }
}
