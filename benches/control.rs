//! Speed of the real-time law and of the simulator (targets: one axis's tick under 100 ns; the
//! closed-loop simulation at 2 million ticks per second or more), of the whole design for both
//! axes (target under 1 ms), of its robustness assessment (margins and mismatch screen; no
//! target, it runs once before the loop) and of the stability lobes (both axes, both tool
//! states, 2000 speeds: target under 50 ms), and of the chatter detector's update (off the
//! control thread; target: a tenth of a 100 us tick). The law is timed on sim.toml as shipped and on the
//! paper's lathe (no amplifier lag, no roll-off: the law's states without them), in one run.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use lathe_avc::config::{embedded_default, load_str};
use lathe_avc::config_design::{Robustness, design};
use lathe_avc::plant::sim_plant_spec;
use lathe_control::AxisOutput;
use lathe_hal::sim::SimPlant;
use lathe_hal::{AXES, AxisReading, Reading};
use std::hint::black_box;

fn benches(c: &mut Criterion) {
    let loaded = match embedded_default() {
        Ok(l) => l,
        Err(e) => panic!("{e}"),
    };
    let d = design(&loaded.config).unwrap_or_else(|e| panic!("{e}"));

    // configs/sim.toml (15 states: tool 2, force model 4, 3 resonators, hardness, bias, one
    // past command) and the same with a 1.3-tick delay (16 states: two past commands).
    let sixteen = load_str(
        &include_str!("../configs/sim.toml").replacen(
            "[controller]\n",
            "[controller]\nactuation_delay_s = 1.3e-4\n",
            1,
        ),
        "sim-16-states.toml",
        std::path::Path::new("configs"),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let d16 = design(&sixteen.config).unwrap_or_else(|e| panic!("{e}"));
    let paper = load_str(
        &paper_lathe(include_str!("../configs/sim.toml")),
        "sim-paper-lathe.toml",
        std::path::Path::new("configs"),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let d_paper = design(&paper.config).unwrap_or_else(|e| panic!("{e}"));
    for (design, label) in [
        (&d, "sim.toml"),
        (&d16, "sim.toml, 1.3-tick delay"),
        (&d_paper, "sim.toml on the paper's lathe"),
    ] {
        let states = design.axes[0].model.states();
        let mut controller = design.controller().unwrap_or_else(|e| panic!("{e}"));
        c.bench_function(
            &format!("control tick, one axis ({states} states, {label})"),
            |b| {
                let law = controller.axis_mut(0).unwrap_or_else(|| panic!("axis"));
                let mut y = 1e-9;
                b.iter(|| {
                    y = -y;
                    black_box(law.tick(Some(black_box(y)), true))
                })
            },
        );
    }

    let spec = sim_plant_spec(&loaded.config, 1).unwrap_or_else(|e| panic!("{e}"));
    let mut group = c.benchmark_group("closed-loop simulation");
    group.throughput(Throughput::Elements(1));
    group.bench_function(
        "tick: truth plant x4 substeps, microhardness, modes, probe, law; both axes",
        |b| {
            let mut plant = SimPlant::new(spec.clone());
            let mut law = d.controller().unwrap_or_else(|e| panic!("{e}"));
            let mut out = [AxisOutput::default(); AXES];
            b.iter(|| {
                let reading = Reading {
                    axes: [plant.probe(0), plant.probe(1)],
                    counter: 0,
                    sensor_fault: false,
                };
                law.tick(&reading, true, &mut out);
                plant.step(&[out[0].force_applied_n, out[1].force_applied_n]);
                black_box(&out);
            })
        },
    );
    group.finish();

    let rate_hz = loaded.config.controller.loop_rate_hz;
    let mut detector = lathe_control::ChatterDetector::new(
        loaded.config.chatter.settings(rate_hz),
        loaded.config.cutting.spindle_speed_rpm,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let mut plant = SimPlant::new(spec.clone());
    let probe: Vec<[f64; AXES]> = (0..20_000)
        .map(|_| {
            plant.step(&[0.0, 0.0]);
            [plant.probe(0).displacement_m, plant.probe(1).displacement_m]
        })
        .collect();
    c.bench_function(
        "chatter detector, one probe sample of both axes (off the control thread)",
        |b| {
            let mut k = 0;
            b.iter(|| {
                k = (k + 1) % probe.len();
                black_box(detector.update(black_box(probe[k])))
            })
        },
    );

    c.bench_function(
        "design, both axes (2 DAREs and the regulator equations each, poles, closed loop)",
        |b| b.iter(|| black_box(design(black_box(&loaded.config)))),
    );
    c.bench_function(
        "robustness, both axes (margins on 4000 frequencies, the screen and its 8 corners with covariances)",
        |b| b.iter(|| black_box(Robustness::assess(black_box(&d), &loaded.config))),
    );
    c.bench_function(
        "stability lobes, both axes, passive and controlled, 2000 speeds (design model)",
        |b| {
            b.iter(|| {
                black_box(lathe_avc::chatter::lobes(
                    black_box(&loaded.config),
                    &d,
                    &lathe_avc::chatter::LobeOptions::DEFAULT,
                ))
            })
        },
    );
    let _ = AxisReading::default();
}

/// `text` without the amplifier's lag and the roll-off: the law's states of the paper's lathe.
fn paper_lathe(text: &str) -> String {
    text.lines()
        .filter(|l| {
            let t = l.trim_start();
            !(t.starts_with("bandwidth_hz") || t.starts_with("control_rolloff_"))
        })
        .collect::<Vec<_>>()
        .join("\n")
}

criterion_group!(control, benches);
criterion_main!(control);
