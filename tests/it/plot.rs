//! Writes real figures into a temporary directory and checks the files a person would open.

use lathe_plot::{Panel, PlotError, Series, WIDTH_PX, figure_height_px, write_figure};

/// A 10 s trace at 100 kHz (10^6 points): a 40 Hz oscillation of a few micrometres with a
/// slow drift and a short dropout of NaNs, like a displacement probe record.
fn displacement_trace() -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = 1_000_000;
    let t: Vec<f64> = (0..n).map(|i| i as f64 * 1e-5).collect();
    let open: Vec<f64> = t
        .iter()
        .map(|&t| 3e-6 * (2.0 * std::f64::consts::PI * 40.0 * t).sin() + 2e-7 * t)
        .collect();
    let mut closed: Vec<f64> = open.iter().map(|x| 0.45 * x).collect();
    for v in &mut closed[500_000..500_100] {
        *v = f64::NAN;
    }
    (t, open, closed)
}

#[test]
fn figure_is_written_as_png_and_svg() {
    let dir = tempfile::tempdir().expect("temp dir");
    let (t, open, closed) = displacement_trace();
    let force: Vec<f64> = open.iter().map(|x| -1.4e7 * x).collect();
    let panels = [
        Panel {
            title: "Tool displacement, radial",
            x_label: "time [s]",
            y_label: "displacement [m]",
            series: vec![
                Series {
                    label: "without control",
                    x: &t,
                    y: &open,
                },
                Series {
                    label: "with control",
                    x: &t,
                    y: &closed,
                },
            ],
            hlines: vec![],
            ..Panel::default()
        },
        Panel {
            title: "Control force, radial",
            x_label: "time [s]",
            y_label: "force [N]",
            series: vec![Series {
                label: "control force",
                x: &t,
                y: &force,
            }],
            hlines: vec![
                (60.0, "actuator force limit"),
                (-60.0, "actuator force limit"),
            ],
            ..Panel::default()
        },
        Panel {
            title: "Short record",
            x_label: "time [s]",
            y_label: "hardness [HV]",
            series: vec![Series {
                label: "",
                x: &[0.0, 1.0, 2.0],
                y: &[107.0, 104.0, 109.0],
            }],
            hlines: vec![],
            ..Panel::default()
        },
    ];
    let stem = dir.path().join("figs").join("fig10_displacement");
    let (png, svg) = write_figure(&stem, "Closed-loop study", &panels).expect("figure written");
    assert!(png.ends_with("fig10_displacement.png") && svg.ends_with("fig10_displacement.svg"));

    let image = image::open(&png).expect("PNG decodes");
    assert_eq!(image.width(), WIDTH_PX);
    assert_eq!(image.height(), figure_height_px(panels.len()));

    let text = std::fs::read_to_string(&svg).expect("SVG readable");
    for label in [
        "Closed-loop study",
        "Tool displacement, radial",
        "without control",
        "with control",
        "actuator force limit",
        "displacement [m]",
        "time [s]",
        "hardness [HV]",
    ] {
        assert!(text.contains(label), "SVG lacks {label:?}");
    }
    assert_eq!(
        text.matches("actuator force limit").count(),
        1,
        "legend entry repeated"
    );
    assert!(
        text.len() < 2_000_000,
        "decimation missing: SVG is {} bytes",
        text.len()
    );

    if let Ok(keep) = std::env::var("LATHE_AVC_KEEP_PLOT") {
        std::fs::copy(&png, format!("{keep}.png")).expect("copy png");
        std::fs::copy(&svg, format!("{keep}.svg")).expect("copy svg");
    }
}

#[test]
fn all_nan_and_constant_series_still_draw() {
    let dir = tempfile::tempdir().expect("temp dir");
    let nan = [f64::NAN; 4];
    let panels = [
        Panel {
            title: "nothing finite",
            x_label: "x",
            y_label: "y",
            series: vec![Series {
                label: "nan",
                x: &nan,
                y: &nan,
            }],
            hlines: vec![(f64::INFINITY, "bad limit")],
            ..Panel::default()
        },
        Panel {
            title: "constant",
            x_label: "x",
            y_label: "y",
            series: vec![Series {
                label: "flat",
                x: &[0.0, 1.0],
                y: &[2.5e-9, 2.5e-9],
            }],
            hlines: vec![],
            ..Panel::default()
        },
    ];
    let (png, svg) = write_figure(&dir.path().join("edge"), "edge cases", &panels).expect("drawn");
    assert!(png.exists() && svg.exists());
}

#[test]
fn errors_name_the_file() {
    let dir = tempfile::tempdir().expect("temp dir");
    let stem = dir.path().join("bad");
    let panels = [Panel {
        title: "t",
        x_label: "x",
        y_label: "y",
        series: vec![Series {
            label: "short",
            x: &[0.0, 1.0],
            y: &[0.0],
        }],
        hlines: vec![],
        ..Panel::default()
    }];
    let err = write_figure(&stem, "t", &panels).unwrap_err();
    assert!(matches!(err, PlotError::LengthMismatch { .. }));
    assert!(err.to_string().contains("bad.png"), "{err}");

    let err = write_figure(&stem, "t", &[]).unwrap_err();
    assert!(err.to_string().contains("bad.png"), "{err}");

    // A parent "directory" that is a file cannot hold the figure.
    let file = dir.path().join("plain_file");
    std::fs::write(&file, b"x").expect("write");
    let ok_panels = [Panel {
        series: vec![],
        ..panels[0].clone()
    }];
    let err = write_figure(&file.join("fig"), "t", &ok_panels).unwrap_err();
    assert!(err.to_string().contains("plain_file"), "{err}");
}
