//! A cell grid of partner particles at fixed positions in their own frame: the
//! frozen particles of a wall in the frame that moves with it, the constituents of a
//! rigid body in its body frame. Only particles of the fluid look into it, so pairs
//! of two partners are never visited.

/// Partner particles at fixed positions in their own frame (a wall's, a body's),
/// sorted into a cell grid at least a cutoff wide.
#[derive(Clone, Debug)]
pub struct PartnerGrid {
    /// The grid's lower corner and cell sizes, and cells per axis (1 along the axes
    /// of dimension D and beyond).
    lower: [f64; 3],
    cell: [f64; 3],
    cells: [usize; 3],
    /// Whether each axis wraps (the periodic axes of the box).
    periodic: [bool; 3],
    lengths: [f64; 3],
    /// `start[c]..start[c + 1]` are the particles of cell c.
    start: Vec<u32>,
    /// The positions, in cell order.
    pub positions: Vec<[f64; 3]>,
    /// Their tags.
    pub tags: Vec<u32>,
}

impl PartnerGrid {
    /// The grid of `points` (tagged from `first_tag` on in their order) within
    /// `lower..upper` along the open axes, the whole box along the periodic ones.
    pub fn new(
        points: Vec<[f64; 3]>,
        first_tag: u32,
        lower: [f64; 3],
        upper: [f64; 3],
        cutoff: f64,
        box_: &Axes,
    ) -> Self {
        let mut cell = [1.0; 3];
        let mut cells = [1usize; 3];
        let mut lo = lower;
        for a in 0..box_.d {
            if box_.periodic[a] {
                lo[a] = 0.0;
                let n = (box_.lengths[a] / cutoff).floor() as usize;
                // Fewer than three cells would visit a cell twice among the neighbours.
                cells[a] = if n >= 3 { n } else { 1 };
                cell[a] = box_.lengths[a] / cells[a] as f64;
            } else {
                // Cells at least a cutoff wide, so that the neighbours reach every partner.
                let n = ((upper[a] - lower[a]) / cutoff).floor().max(1.0) as usize;
                cells[a] = n;
                cell[a] = ((upper[a] - lower[a]) / n as f64).max(cutoff);
            }
        }
        let mut f = PartnerGrid {
            lower: lo,
            cell,
            cells,
            periodic: box_.periodic,
            lengths: box_.lengths,
            start: vec![],
            positions: vec![],
            tags: vec![],
        };
        let total = cells[0] * cells[1] * cells[2];
        let of: Vec<usize> = points.iter().map(|p| f.cell_of(p)).collect();
        let mut count = vec![0u32; total + 1];
        for &c in &of {
            count[c + 1] += 1;
        }
        for c in 0..total {
            count[c + 1] += count[c];
        }
        let mut next = count.clone();
        let mut positions = vec![[0.0; 3]; points.len()];
        let mut tags = vec![0; points.len()];
        for (k, (p, &c)) in points.iter().zip(&of).enumerate() {
            let at = next[c] as usize;
            positions[at] = *p;
            tags[at] = first_tag + k as u32;
            next[c] += 1;
        }
        f.start = count;
        f.positions = positions;
        f.tags = tags;
        f
    }

    fn index(&self, x: &[f64; 3], a: usize) -> isize {
        ((x[a] - self.lower[a]) / self.cell[a]).floor() as isize
    }

    fn cell_of(&self, x: &[f64; 3]) -> usize {
        let mut c = 0;
        for a in (0..3).rev() {
            let k = self.index(x, a).clamp(0, self.cells[a] as isize - 1) as usize;
            c = c * self.cells[a] + k;
        }
        c
    }

    /// Call `f(separation q − p_j, tag_j)` for every frozen particle j in the cells
    /// around the point `q` (wall frame), the separation taken to the nearest image
    /// along the periodic axes; in a fixed order.
    #[inline]
    pub fn around(&self, q: &[f64; 3], mut f: impl FnMut([f64; 3], u32)) {
        let mut range = [(0isize, 0isize); 3];
        for a in 0..3 {
            let n = self.cells[a] as isize;
            if n == 1 {
                range[a] = (0, 0);
            } else {
                let k = self.index(q, a);
                range[a] = (k - 1, k + 1);
            }
        }
        for kz in range[2].0..=range[2].1 {
            let Some(cz) = self.wrap_index(kz, 2) else { continue };
            for ky in range[1].0..=range[1].1 {
                let Some(cy) = self.wrap_index(ky, 1) else { continue };
                for kx in range[0].0..=range[0].1 {
                    let Some(cx) = self.wrap_index(kx, 0) else { continue };
                    let c = (cz * self.cells[1] + cy) * self.cells[0] + cx;
                    for j in self.start[c] as usize..self.start[c + 1] as usize {
                        let p = &self.positions[j];
                        let mut d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
                        for a in 0..3 {
                            if self.periodic[a] {
                                let l = self.lengths[a];
                                if d[a] > 0.5 * l {
                                    d[a] -= l;
                                } else if d[a] < -0.5 * l {
                                    d[a] += l;
                                }
                            }
                        }
                        f(d, self.tags[j]);
                    }
                }
            }
        }
    }

    fn wrap_index(&self, k: isize, a: usize) -> Option<usize> {
        let n = self.cells[a] as isize;
        if self.periodic[a] && n > 1 {
            Some(k.rem_euclid(n) as usize)
        } else if (0..n).contains(&k) {
            Some(k as usize)
        } else {
            None
        }
    }
}

/// The axes a grid lives on: the dimension, the box lengths and which axes wrap
/// (only the first `d` axes exist).
#[derive(Clone, Copy, Debug)]
pub struct Axes {
    /// The dimension.
    pub d: usize,
    /// The box lengths.
    pub lengths: [f64; 3],
    /// Which axes are periodic.
    pub periodic: [bool; 3],
}
