use fpmd_analysis::plot::{correlation_plot, profile_plot, rdf_plot, Axes, Points, Reference, SIZE};
use fpmd_analysis::rdf::{Rdf, RdfSettings};
use fpmd_core::boundary::SimBox;
use fpmd_core::math::{Vect, D3};
use std::path::PathBuf;

fn out(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("fpmd-analysis-plot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// A PNG: the signature, an IHDR chunk first with the expected size, an IEND at the end.
fn assert_png(path: &PathBuf) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}: not a PNG", path.display());
    assert_eq!(&bytes[12..16], b"IHDR");
    let width = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let height = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    assert_eq!((width, height), SIZE);
    assert_eq!(&bytes[bytes.len() - 8..bytes.len() - 4], b"IEND");
    // Text and markers were drawn: far more than a blank image compresses to.
    assert!(bytes.len() > 5000, "{}: {} bytes", path.display(), bytes.len());
    std::fs::remove_file(path).unwrap();
}

#[test]
fn each_kind_of_plot_writes_a_png() {
    let y: Vec<f64> = (0..20).map(|b| b as f64 + 0.5).collect();
    let v: Vec<f64> = y
        .iter()
        .map(|&y| {
            if y < 10.0 {
                0.01 * y * (10.0 - y)
            } else {
                -0.01 * (y - 10.0) * (20.0 - y)
            }
        })
        .collect();
    let err = vec![0.02; 20];
    let parabola = |y: f64| {
        if y < 10.0 {
            0.01 * y * (10.0 - y)
        } else {
            -0.01 * (y - 10.0) * (20.0 - y)
        }
    };
    let path = out("profile.png");
    profile_plot(
        &path,
        &Axes {
            title: "Periodic Poiseuille flow",
            x_label: "y",
            y_label: "v_x(y)",
        },
        &Points {
            x: &y,
            y: &v,
            err: Some(&err),
            label: "measured",
        },
        Some(&Reference {
            label: "fit, η = 1.70 ± 0.02",
            f: &parabola,
        }),
    )
    .unwrap();
    assert_png(&path);

    let t: Vec<f64> = (0..200).map(|l| l as f64 * 0.05).collect();
    let c: Vec<f64> = t.iter().map(|t| (-t).exp()).collect();
    let ce = vec![0.01; 200];
    let path = out("acf.png");
    correlation_plot(
        &path,
        &Axes {
            title: "Velocity autocorrelation",
            x_label: "t",
            y_label: "⟨v(0)·v(t)⟩ / ⟨v²⟩",
        },
        &Points {
            x: &t,
            y: &c,
            err: Some(&ce),
            label: "VACF",
        },
        Some(&Reference {
            label: "exp(-t/τ)",
            f: &|t: f64| (-t).exp(),
        }),
    )
    .unwrap();
    assert_png(&path);

    let sim_box = SimBox::<D3>::new(Vect([4.0; 3]), [true; 3]);
    let mut rdf = Rdf::<D3>::new(
        RdfSettings {
            r_max: 2.0,
            nbins: 50,
            types: 1,
        },
        &sim_box,
    )
    .unwrap();
    let x: Vec<Vect<3>> = (0..64)
        .map(|i| Vect([(i % 4) as f64, ((i / 4) % 4) as f64, (i / 16) as f64]))
        .collect();
    rdf.sample(&sim_box, &x, None);
    let path = out("rdf.png");
    rdf_plot(&path, "g(r), simple cubic", &rdf.finish()).unwrap();
    assert_png(&path);
    std::fs::remove_dir(path.parent().unwrap()).unwrap();
}
