use crate::Gen;
use fpmd_analysis::rdf::{shell_volume, Rdf, RdfSettings};
use fpmd_core::boundary::SimBox;
use fpmd_core::math::{Dim, Vect, VectorOps, D2, D3};

fn uniform_points<D: Dim>(gen: &mut Gen, n: usize, sim_box: &SimBox<D>) -> Vec<D::Vector> {
    (0..n)
        .map(|_| {
            let mut x = D::Vector::zero();
            for k in 0..D::D {
                x[k] = gen.uniform() * sim_box.lengths[k];
            }
            x
        })
        .collect()
}

fn ideal_gas<D: Dim>(lengths: D::Vector, n: usize, r_max: f64, seed: u64) {
    let mut gen = Gen::new(seed);
    let sim_box = SimBox::<D>::new(lengths, [true; 3]);
    let settings = RdfSettings {
        r_max,
        nbins: 40,
        types: 1,
    };
    let mut rdf = Rdf::<D>::new(settings, &sim_box).unwrap();
    for _ in 0..60 {
        let x = uniform_points(&mut gen, n, &sim_box);
        rdf.sample(&sim_box, &x, None);
    }
    let g = rdf.finish();
    let mut chi2 = 0.0;
    // The first bins hold few pairs; from the second on the errors are Gaussian enough.
    for e in &g.g[1..] {
        let z = (e.mean - 1.0) / e.stderr;
        assert!(z.abs() < 4.0, "ideal gas g = {} ± {} ({z:.1} σ)", e.mean, e.stderr);
        chi2 += z * z;
    }
    let chi2 = chi2 / (g.g.len() - 1) as f64;
    assert!(chi2 > 0.4 && chi2 < 2.0, "χ²/bin {chi2}: the error bars are off");
}

#[test]
fn ideal_gas_has_g_equal_to_one_3d() {
    ideal_gas::<D3>(Vect([10.0, 10.0, 12.0]), 1000, 4.5, 51);
}

#[test]
fn ideal_gas_has_g_equal_to_one_2d() {
    ideal_gas::<D2>(Vect([20.0, 16.0]), 1000, 7.0, 52);
}

/// A simple cubic lattice (spacing 1, jittered by 10⁻³): shells at 1, √2, √3, 2, √5
/// with 6, 12, 8, 6, 24 neighbours; with a checkerboard of two types the nearest
/// neighbours are all of the other type.
#[test]
fn simple_cubic_lattice_has_its_shells_and_coordination_numbers() {
    let mut gen = Gen::new(53);
    let m = 8;
    let sim_box = SimBox::<D3>::new(Vect([m as f64; 3]), [true; 3]);
    let mut rdf = Rdf::<D3>::new(
        RdfSettings {
            r_max: 2.5,
            nbins: 250,
            types: 2,
        },
        &sim_box,
    )
    .unwrap();
    for _ in 0..3 {
        let mut x = Vec::new();
        let mut types = Vec::new();
        for i in 0..m {
            for j in 0..m {
                for k in 0..m {
                    let mut jitter = || 1e-3 * (2.0 * gen.uniform() - 1.0);
                    x.push(Vect([i as f64 + jitter(), j as f64 + jitter(), k as f64 + jitter()]));
                    types.push(((i + j + k) % 2) as u32);
                }
            }
        }
        rdf.sample(&sim_box, &x, Some(&types));
    }
    let g = rdf.finish();
    for (r, z) in [
        (1.0, 6.0),
        (2f64.sqrt(), 12.0),
        (3f64.sqrt(), 8.0),
        (2.0, 6.0),
        (5f64.sqrt(), 24.0),
    ] {
        let n = g.coordination(r - 0.05, r + 0.05);
        assert!(
            (n.mean - z).abs() < 1e-9,
            "shell at {r}: {} neighbours, not {z}",
            n.mean
        );
        // The peak is in the bin of r.
        let lo = ((r - 0.05) / g.bin_width) as usize;
        let peak = (lo..lo + 10)
            .max_by(|&a, &b| g.g[a].mean.total_cmp(&g.g[b].mean))
            .unwrap();
        assert!((g.r[peak] - r).abs() <= g.bin_width, "peak at {} not {r}", g.r[peak]);
    }
    assert!(g.coordination(0.0, 0.95).mean == 0.0);
    assert!(g.coordination(1.05, 1.36).mean == 0.0);
    // Partials: (0,0), (0,1), (1,1).
    assert_eq!(g.partial.len(), 3);
    let first = ((1.0 - 0.05) / g.bin_width) as usize..((1.0 + 0.05) / g.bin_width) as usize;
    let second = ((2f64.sqrt() - 0.05) / g.bin_width) as usize..((2f64.sqrt() + 0.05) / g.bin_width) as usize;
    let sum = |p: usize, bins: std::ops::Range<usize>| bins.map(|k| g.partial[p].g[k].mean).sum::<f64>();
    assert_eq!(sum(0, first.clone()), 0.0);
    assert_eq!(sum(2, first.clone()), 0.0);
    assert!(sum(1, first) > 0.0);
    assert_eq!(sum(1, second.clone()), 0.0);
    assert!(sum(0, second) > 0.0);
}

/// The cell list finds exactly the pairs of a direct O(N²) loop, also when an axis
/// has fewer than three cells (here 2 × 4 cells).
#[test]
fn cell_list_matches_all_pairs() {
    let mut gen = Gen::new(54);
    let sim_box = SimBox::<D2>::new(Vect([5.0, 10.0]), [true; 3]);
    let (r_max, nbins) = (2.4, 24);
    let x = uniform_points(&mut gen, 400, &sim_box);
    let mut rdf = Rdf::<D2>::new(RdfSettings { r_max, nbins, types: 1 }, &sim_box).unwrap();
    rdf.sample(&sim_box, &x, None);
    let g = rdf.finish();
    let mut hist = vec![0.0; nbins];
    for i in 0..x.len() {
        for j in i + 1..x.len() {
            let r = sim_box.minimum_image(x[i] - x[j]).norm();
            if r < r_max {
                hist[(r / (r_max / nbins as f64)) as usize] += 1.0;
            }
        }
    }
    let n = x.len() as f64;
    let dr = r_max / nbins as f64;
    for k in 0..nbins {
        let ideal = n * (n - 1.0) / sim_box.volume() * shell_volume(2, k as f64 * dr, (k + 1) as f64 * dr);
        assert!((g.g[k].mean - 2.0 * hist[k] / ideal).abs() < 1e-12, "bin {k}");
    }
    let mut csv = Vec::new();
    g.write_csv(&mut csv).unwrap();
    assert!(String::from_utf8(csv).unwrap().starts_with("r,g,g_err,n,n_err\n"));
}

#[test]
fn too_long_a_range_is_refused() {
    let sim_box = SimBox::<D3>::new(Vect([4.0, 4.0, 4.0]), [true; 3]);
    let e = Rdf::<D3>::new(
        RdfSettings {
            r_max: 2.5,
            nbins: 10,
            types: 1,
        },
        &sim_box,
    )
    .err()
    .unwrap();
    assert!(e.0.contains("rdf.r_max = 2.5"), "{e}");
    let open = SimBox::<D3>::new(Vect([10.0, 10.0, 10.0]), [true, false, true]);
    assert!(Rdf::<D3>::new(
        RdfSettings {
            r_max: 2.0,
            nbins: 10,
            types: 1
        },
        &open
    )
    .is_err());
}
