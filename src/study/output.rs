//! Writing a study: per-axis trace CSVs, `summary.json`, and figures mirroring the paper's
//! figures 8-12 (PNG and SVG).

use super::{Study, StudyError};
use crate::plot::{Panel, Series, write_figure};
use lathe_hal::{AXES, Axis};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Everything a study wrote.
#[derive(Debug, Clone, Default)]
pub struct StudyFiles {
    /// All files, in writing order.
    pub files: Vec<PathBuf>,
}

/// Writes the study into `dir` (created when missing).
pub fn write_outputs(study: &Study, dir: &Path) -> Result<StudyFiles, StudyError> {
    let io = |path: &Path| {
        let path = path.display().to_string();
        move |source| StudyError::Write { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let mut files = StudyFiles::default();
    for axis in Axis::ALL {
        let path = dir.join(format!("traces-{}.csv", axis.name()));
        write_traces(study, axis.index(), &path).map_err(io(&path))?;
        files.files.push(path);
    }
    let summary_path = dir.join("summary.json");
    let json = serde_json::to_string_pretty(&study.summary).map_err(|e| StudyError::Write {
        path: summary_path.display().to_string(),
        source: e.into(),
    })?;
    std::fs::write(&summary_path, json + "\n").map_err(io(&summary_path))?;
    files.files.push(summary_path);
    write_figures(study, dir, &mut files)?;
    Ok(files)
}

fn write_traces(study: &Study, axis: usize, path: &Path) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(
        w,
        "time_s,displacement_open_m,displacement_closed_m,measured_closed_m,force_applied_N,force_lqg_N,force_p_N,\
         cutting_force_open_N,cutting_force_closed_N,base_force_N,estimated_cutting_force_N,displacement_random_only_m,\
         measured_open_m"
    )?;
    let (o, c, r) = (
        &study.open.axes[axis],
        &study.closed.axes[axis],
        &study.random_only.axes[axis],
    );
    for k in 0..c.displacement_m.len() {
        writeln!(
            w,
            "{},{},{},{},{},{},{},{},{},{},{},{},{}",
            k as f64 * study.tick_s,
            o.displacement_m[k],
            c.displacement_m[k],
            c.measured_m[k],
            c.force_applied_n[k],
            c.force_lqg_n[k],
            c.force_p_n[k],
            o.cutting_force_n[k],
            c.cutting_force_n[k],
            o.base_force_n[k],
            c.estimated_cutting_force_n[k],
            r.displacement_m[k],
            o.measured_m[k],
        )?;
    }
    w.flush()
}

/// Each axis's displacement about its mean, in micrometres.
fn displacement_um(run: &super::RunTrace) -> Vec<Vec<f64>> {
    run.axes
        .iter()
        .map(|a| dynamic(&a.displacement_m, 1e6))
        .collect()
}

/// Samples about their mean, scaled (e.g. to micrometres).
fn dynamic(values: &[f64], scale: f64) -> Vec<f64> {
    let m = super::mean(values);
    values.iter().map(|v| (v - m) * scale).collect()
}

fn write_figures(study: &Study, dir: &Path, files: &mut StudyFiles) -> Result<(), StudyError> {
    let n = study.closed.axes[0].displacement_m.len();
    let t: Vec<f64> = (0..n).map(|k| k as f64 * study.tick_s).collect();
    let names = Axis::ALL.map(Axis::name);
    let mut figure = |stem: &str, title: &str, panels: Vec<Panel<'_>>| -> Result<(), StudyError> {
        let (png, svg) = write_figure(&dir.join(stem), title, &panels)
            .map_err(|e| StudyError::Plot(e.to_string()))?;
        files.files.extend([png, svg]);
        Ok(())
    };

    let base: Vec<&[f64]> = study
        .open
        .axes
        .iter()
        .map(|a| a.base_force_n.as_slice())
        .collect();
    let panels = (0..AXES)
        .map(|i| single(names[i], "force (N)", &t, "base force", base[i]))
        .collect();
    figure(
        "fig08-base-force",
        "Fig. 8: force transmitted to the cutter from the machine-tool structure",
        panels,
    )?;

    let random = displacement_um(&study.random_only);
    let panels = (0..AXES)
        .map(|i| {
            single(
                names[i],
                "displacement (um)",
                &t,
                "passive tool, microhardness force only",
                &random[i],
            )
        })
        .collect();
    figure(
        "fig09-random-displacement",
        "Fig. 9: random cutter displacement due to random microhardness",
        panels,
    )?;

    let open = displacement_um(&study.open);
    let closed = displacement_um(&study.closed);
    let panels = (0..AXES)
        .map(|i| {
            pair(
                names[i],
                "dynamic displacement (um)",
                &t,
                ("without control", &open[i]),
                ("with control", &closed[i]),
            )
        })
        .collect();
    figure(
        "fig10-displacement",
        "Fig. 10: tool dynamic displacement with and without control",
        panels,
    )?;

    let limits: Vec<f64> = study.design.axes.iter().map(|a| a.force_limit_n).collect();
    let panels = (0..AXES)
        .map(|i| {
            let mut p = single(
                names[i],
                "force (N)",
                &t,
                "applied control force",
                &study.closed.axes[i].force_applied_n,
            );
            p.hlines = vec![(limits[i], "+ force limit"), (-limits[i], "- force limit")];
            p
        })
        .collect();
    figure(
        "fig11-control-force",
        "Fig. 11: control force against the actuator's limit",
        panels,
    )?;

    let panels = (0..AXES)
        .map(|i| {
            pair(
                names[i],
                "cutting force (N)",
                &t,
                ("without control", &study.open.axes[i].cutting_force_n),
                ("with control", &study.closed.axes[i].cutting_force_n),
            )
        })
        .collect();
    figure(
        "fig12-cutting-force",
        "Fig. 12: cutting force with and without control",
        panels,
    )
}

fn single<'a>(
    title: &'a str,
    y_label: &'a str,
    t: &'a [f64],
    label: &'a str,
    y: &'a [f64],
) -> Panel<'a> {
    Panel {
        title,
        x_label: "time (s)",
        y_label,
        series: vec![Series { label, x: t, y }],
        hlines: Vec::new(),
        ..Panel::default()
    }
}

fn pair<'a>(
    title: &'a str,
    y_label: &'a str,
    t: &'a [f64],
    a: (&'a str, &'a [f64]),
    b: (&'a str, &'a [f64]),
) -> Panel<'a> {
    Panel {
        title,
        x_label: "time (s)",
        y_label,
        series: vec![
            Series {
                label: a.0,
                x: t,
                y: a.1,
            },
            Series {
                label: b.0,
                x: t,
                y: b.1,
            },
        ],
        hlines: Vec::new(),
        ..Panel::default()
    }
}
