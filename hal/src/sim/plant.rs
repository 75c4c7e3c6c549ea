//! The truth plant: the tool holder's structure (eq. 25, the tool's own modes, the amplifier's
//! lag) integrated exactly over piecewise-constant forces; the cutting force (static + dynamic
//! model + microhardness) on the edge, driven by the regenerative chip thickness
//! h0 + x(t) - mu x(t - T) and zero out of the cut; the actuator's hysteresis; the
//! machine-structure base force; the probe. Stepping never allocates.

use super::cut::{Hysteresis, SurfaceMemory};
use super::exact::PieceCache;
use super::spec::{
    AxisPlantSpec, ForceModelSpec, MAX_STRUCTURE_STATES, MicrohardnessSpec, ModeSpec, ProbeSpec,
    STRUCTURE_INPUTS, SimPlantSpec, StructureSpec,
};
use super::spindle::SpindleClock;
use crate::{AXES, AxisReading};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// The largest force-model order the plant steps (matches the controller's limit).
pub const MAX_FORCE_STATES: usize = 9;

/// The largest number of truth steps per tick.
pub const MAX_OVERSAMPLE: u32 = 64;

/// Random streams: one per source, so that the disturbance realization does not depend on what
/// the controller does (the passive and the controlled runs see the same forces).
const STREAM_MICROHARDNESS: u64 = 1;
const STREAM_MODES: u64 = 10; // + axis
const STREAM_PROBE: u64 = 20; // + axis
const STREAM_SPINDLE: u64 = 30; // + axis
const STREAM_SPINDLE_SPEED: u64 = 40;

const INPUT_COMMAND: usize = 0;
const INPUT_EDGE: usize = 1;
const INPUT_HOLDER: usize = 2;

type State = [f64; MAX_STRUCTURE_STATES];

/// What happened on one axis during the last tick (for traces and studies; not visible to the
/// controller).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxisTruth {
    /// True displacement at the probe at the start of the tick (the sampling instant), m.
    pub displacement_m: f64,
    /// True velocity at the probe at the start of the tick, m/s.
    pub velocity_m_s: f64,
    /// True displacement of the cutting edge at the start of the tick, m.
    pub edge_displacement_m: f64,
    /// Actuator force (after the amplifier's limit, lag and hysteresis), mean over the tick, N.
    pub actuator_force_n: f64,
    /// Cutting force (static + dynamic, scaled by the hardness), mean over the tick, N.
    pub cutting_force_n: f64,
    /// The part of it that acted on the tool, N.
    pub cutting_force_on_tool_n: f64,
    /// Base force from the machine structure, mean over the tick, N.
    pub base_force_n: f64,
    /// Mean of the probe-point displacement over the tick's truth steps (at each step's
    /// start), m.
    pub substep_mean_m: f64,
    /// Mean square of the same, m^2 (with the mean: the motion between samples).
    pub substep_mean_square_m2: f64,
    /// Chip thickness h0 + dh at the start of the tick, m (h0 the static chip reserve; in the
    /// force model's units).
    pub chip_thickness_m: f64,
    /// Share of the tick's truth steps with the edge out of the cut (chip thickness <= 0, or
    /// the cutting force down to zero).
    pub out_of_cut_fraction: f64,
    /// Whether the tool sat on an actuator end stop during the tick.
    pub at_end_stop: bool,
}

/// The most force commands waiting to act (a delay of several ticks, with a command per tick).
const MAX_PENDING: usize = 16;

/// Force commands waiting for their instant, and the force the amplifier outputs now.
#[derive(Debug, Clone)]
struct ActuatorSchedule {
    pending: [(f64, [f64; AXES]); MAX_PENDING],
    head: usize,
    len: usize,
    current: [f64; AXES],
    overflows: u64,
}

impl ActuatorSchedule {
    fn new() -> Self {
        Self {
            pending: [(0.0, [0.0; AXES]); MAX_PENDING],
            head: 0,
            len: 0,
            current: [0.0; AXES],
            overflows: 0,
        }
    }

    /// Queues `force` to act from `at_s` on. Commands must come in time order; a full queue
    /// applies its oldest command at once (counted) to make room.
    fn push(&mut self, at_s: f64, force: [f64; AXES]) {
        if self.len == MAX_PENDING {
            self.current = self.pending[self.head].1;
            self.head = (self.head + 1) % MAX_PENDING;
            self.len -= 1;
            self.overflows += 1;
        }
        self.pending[(self.head + self.len) % MAX_PENDING] = (at_s, force);
        self.len += 1;
    }

    /// When the next queued command acts.
    fn next_time(&self) -> Option<f64> {
        (self.len > 0).then(|| self.pending[self.head].0)
    }

    /// Applies the next queued command.
    fn apply_next(&mut self) {
        if self.len > 0 {
            self.current = self.pending[self.head].1;
            self.head = (self.head + 1) % MAX_PENDING;
            self.len -= 1;
        }
    }
}

/// The state of both axes and the random sources.
#[derive(Debug, Clone)]
pub struct SimPlant {
    spec: SimPlantSpec,
    axes: [AxisState; AXES],
    hardness: HeldHardness,
    /// One spindle for both axes: its angle turns their orders, its revolution is their
    /// regenerative delay.
    spindle: SpindleClock,
    actuator: ActuatorSchedule,
    tick: u64,
    substep_s: f64,
    last: [AxisTruth; AXES],
}

#[derive(Debug, Clone)]
struct AxisState {
    structure: State,
    force_states: [f64; MAX_FORCE_STATES],
    /// The force model's input at this tick's start (the chip-thickness deviation), m.
    chip_at_tick_m: f64,
    modes: Vec<[f64; 2]>,
    mode_rng: ChaCha8Rng,
    spindle: Vec<SpindleTone>,
    probe_rng: ChaCha8Rng,
    pieces: PieceCache,
    surface: Option<SurfaceMemory>,
    hysteresis: Hysteresis,
}

/// A spindle order as stepped: F sin(w t + phase), N.
#[derive(Debug, Clone, Copy)]
struct SpindleTone {
    omega_rad_s: f64,
    force_n: f64,
    phase_rad: f64,
}

/// The forces of one truth step besides the command, per axis, held over the step.
#[derive(Debug, Clone, Copy, Default)]
struct StepForces {
    /// On the edge, on top of the continuous cutting stiffness of A, N.
    edge_n: f64,
    /// On the holder: the base force and the hysteresis' share, N.
    holder_n: f64,
    cutting_n: f64,
    on_tool_n: f64,
    base_n: f64,
    actuator_n: f64,
    /// The force the hysteresis was driven with (the lag's output, or the command), N.
    drive_n: f64,
    chip_m: f64,
    out_of_cut: bool,
}

impl SimPlant {
    /// A plant cutting at rest at its operating point (the static deflection under the static
    /// cutting force, so a run starts in steady cutting on a round workpiece), random sources
    /// seeded from `spec.seed`.
    pub fn new(spec: SimPlantSpec) -> Self {
        let substep_s = spec.tick_s / f64::from(spec.oversample.clamp(1, MAX_OVERSAMPLE));
        // A ramp starts at rest under its first depth's static force (the structure is linear
        // in it; the cut's static stiffness, 1 % of the holder's, is left out of this start).
        let start = spec.depth_ramp.map_or(1.0, |r| r.ratio_at(0.0));
        let period_s = spec.spindle_period_s;
        let longest_s = SpindleClock::longest_period(period_s, spec.spindle_wander.rms_fraction);
        let axes = std::array::from_fn(|i| {
            let mut a = AxisState::new(
                &spec.axes[i],
                spec.seed,
                i as u64,
                [period_s, longest_s],
                substep_s,
            );
            a.structure.iter_mut().for_each(|v| *v *= start);
            a
        });
        let hardness = HeldHardness::new(spec.microhardness, spec.seed);
        let spindle = SpindleClock::new(
            period_s,
            spec.tick_s,
            spec.spindle_wander,
            spec.seed,
            STREAM_SPINDLE_SPEED,
        );
        Self {
            spec,
            axes,
            hardness,
            spindle,
            actuator: ActuatorSchedule::new(),
            tick: 0,
            substep_s,
            last: [AxisTruth::default(); AXES],
        }
    }

    /// The specification the plant was built from.
    pub fn spec(&self) -> &SimPlantSpec {
        &self.spec
    }

    /// Ticks advanced so far.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.tick as f64 * self.spec.tick_s
    }

    /// What happened during the last tick, per axis.
    pub fn last_truth(&self) -> &[AxisTruth; AXES] {
        &self.last
    }

    /// True displacement at the probe now, m.
    pub fn displacement_m(&self, axis: usize) -> f64 {
        let s = &self.spec.axes[axis].structure;
        s.dot(&s.c_probe, &self.axes[axis].structure)
    }

    /// True displacement of the cutting edge now, m.
    pub fn edge_displacement_m(&self, axis: usize) -> f64 {
        let s = &self.spec.axes[axis].structure;
        s.dot(&s.c_edge, &self.axes[axis].structure)
    }

    /// The force the amplifier is commanded now (the last command whose instant has come), N.
    pub fn actuator_force_n(&self) -> [f64; AXES] {
        self.actuator.current
    }

    /// Commands that found the queue full and were applied early (should stay 0).
    pub fn schedule_overflows(&self) -> u64 {
        self.actuator.overflows
    }

    /// The probe's reading of the current displacement (draws from the probe's noise stream).
    pub fn probe(&mut self, axis: usize) -> AxisReading {
        let x = self.displacement_m(axis);
        let spec = self.spec.axes[axis].probe;
        let value = probe_reading(&spec, x, &mut self.axes[axis].probe_rng);
        AxisReading {
            displacement_m: value,
            fresh: true,
            device_fault: value.abs() > spec.range_m,
        }
    }

    /// The actuators take `force_n` (clipped to the amplifier's limit) from the simulated time
    /// `at_s` on, exactly, between truth steps if need be. Commands must come in time order;
    /// one for a time already past acts at the start of the next tick.
    pub fn schedule_force(&mut self, at_s: f64, force_n: [f64; AXES]) {
        let applied =
            std::array::from_fn(|i| clamp_force(force_n[i], self.spec.axes[i].force_limit_n));
        self.actuator.push(at_s, applied);
    }

    /// Advances one tick with the actuator forces `force_n`, acting from the start of the tick
    /// (no delay; the simulated backend schedules with its delay instead).
    pub fn step(&mut self, force_n: &[f64; AXES]) {
        self.schedule_force(self.time_s(), *force_n);
        self.advance();
    }

    /// Advances one tick, applying each scheduled command at its instant.
    pub fn advance(&mut self) {
        let t0 = self.time_s();
        let n_sub = self.spec.oversample.clamp(1, MAX_OVERSAMPLE);
        let mut truth: [AxisTruth; AXES] = std::array::from_fn(|i| AxisTruth {
            displacement_m: self.displacement_m(i),
            velocity_m_s: {
                let s = &self.spec.axes[i].structure;
                s.dot(&s.c_probe_velocity, &self.axes[i].structure)
            },
            edge_displacement_m: self.edge_displacement_m(i),
            ..AxisTruth::default()
        });
        let revolution_s = self.spindle.last_revolution_s();
        for state in &mut self.axes {
            if let Some(m) = state.surface.as_mut() {
                m.set_period_s(revolution_s);
            }
        }
        for sub in 0..n_sub {
            let t_start = t0 + f64::from(sub) * self.substep_s;
            // Both axes cut the same material: one hardness per truth step, shared.
            let ratio = self.hardness.ratio_at(t_start);
            let depth = self.spec.depth_ramp.map_or(1.0, |r| r.ratio_at(t_start));
            // The spindle's orders held at their value mid-step (a centred hold: no lag).
            let t_mid = t_start + 0.5 * self.substep_s;
            let angle_s = self.spindle.angle_time_s(t_mid, t0);
            let forces: [StepForces; AXES] =
                std::array::from_fn(|i| self.step_forces(i, ratio * depth, angle_s, sub == 0));
            for (i, f) in forces.iter().enumerate() {
                let x = self.displacement_m(i);
                let t = &mut truth[i];
                t.substep_mean_m += x;
                t.substep_mean_square_m2 += x * x;
                t.cutting_force_n += f.cutting_n;
                t.cutting_force_on_tool_n += f.on_tool_n;
                t.base_force_n += f.base_n;
                t.out_of_cut_fraction += f64::from(u8::from(f.out_of_cut));
                if sub == 0 {
                    t.chip_thickness_m = f.chip_m;
                }
            }
            self.integrate_step(t_start, &forces, &mut truth);
            for i in 0..AXES {
                self.record_surface(i);
            }
        }
        let inv = 1.0 / f64::from(n_sub);
        for (i, t) in truth.iter_mut().enumerate() {
            t.cutting_force_n *= inv;
            t.cutting_force_on_tool_n *= inv;
            t.base_force_n *= inv;
            t.actuator_force_n /= self.spec.tick_s;
            t.substep_mean_m *= inv;
            t.substep_mean_square_m2 *= inv;
            t.out_of_cut_fraction *= inv;
            // The force model's states change once per tick (its sample rate), driven by the
            // chip-thickness deviation at the tick's start, as identified.
            let state = &mut self.axes[i];
            advance_force_model(
                &self.spec.axes[i].force_model,
                &mut state.force_states,
                state.chip_at_tick_m,
            );
        }
        self.spindle.end_tick();
        self.last = truth;
        self.tick += 1;
    }

    /// One truth step of every axis's structure from `t_start`, in pieces split at the
    /// commands' instants.
    fn integrate_step(
        &mut self,
        t_start: f64,
        forces: &[StepForces; AXES],
        truth: &mut [AxisTruth; AXES],
    ) {
        let h = self.substep_s;
        let t_end = t_start + h;
        // The time within which two instants count as the same (rounding of t_k + delay).
        let eps = 1e-9 * h;
        let mut cursor = t_start;
        loop {
            while self.actuator.next_time().is_some_and(|t| t <= cursor + eps) {
                self.actuator.apply_next();
            }
            let piece_end = match self.actuator.next_time() {
                Some(t) if t < t_end - eps => t,
                _ => t_end,
            };
            let whole = cursor == t_start && piece_end == t_end;
            for (i, f) in forces.iter().enumerate() {
                let spec = &self.spec.axes[i];
                let state = &mut self.axes[i];
                let mut inputs = [0.0; STRUCTURE_INPUTS];
                inputs[INPUT_COMMAND] = self.actuator.current[i];
                inputs[INPUT_EDGE] = f.edge_n;
                inputs[INPUT_HOLDER] = f.holder_n;
                let s = &spec.structure;
                let hit = if whole {
                    step_structure(
                        s,
                        &s.a,
                        &s.b,
                        inputs,
                        &mut state.structure,
                        spec.stroke_limit_m,
                    )
                } else {
                    let (a, b) = *state.pieces.get(s, piece_end - cursor);
                    step_structure(s, &a, &b, inputs, &mut state.structure, spec.stroke_limit_m)
                };
                truth[i].at_end_stop |= hit;
                // The force on the holder over the piece: the lag's output, or the command.
                let acting = match s.actuator_state {
                    Some(_) => f.actuator_n,
                    None => self.actuator.current[i] + f.actuator_n - f.drive_n,
                };
                truth[i].actuator_force_n += acting * (piece_end - cursor);
            }
            if piece_end >= t_end {
                break;
            }
            cursor = piece_end;
        }
    }

    /// The forces of one truth step besides the command, at the step's start: the cutting
    /// force on the edge (static + dynamic, scaled by `ratio`: the hardness times the depth
    /// over the spec's, zero out of the
    /// cut, never pulling the tool in), the base force of the machine modes and of the
    /// spindle's orders (at the spindle's time `angle_s`: [`SpindleClock::angle_time_s`]) and
    /// the actuator's hysteresis on the holder. `tick_start`: this step starts a tick (the
    /// force model samples the chip thickness).
    fn step_forces(
        &mut self,
        axis: usize,
        ratio: f64,
        angle_s: f64,
        tick_start: bool,
    ) -> StepForces {
        let spec = &self.spec.axes[axis];
        let state = &mut self.axes[axis];
        let s = &spec.structure;
        let x_edge = s.dot(&s.c_edge, &state.structure);
        let deviation = x_edge - spec.operating_edge_m();
        let mu = spec.regeneration.overlap;
        // The surface one revolution back: at this instant (the chip thickness, the force
        // model's sample) and as held over the step (the force on it).
        let (surface_now, surface_held) = match &state.surface {
            Some(m) => (m.delayed(0.0).0, m.delayed_held_over_step()),
            None => (0.0, 0.0),
        };
        let chip_m = spec.regeneration.chip_reserve_m + deviation - mu * surface_now;
        if tick_start {
            state.chip_at_tick_m = deviation - mu * surface_now;
        }
        let f_states = force_model_states_output(&spec.force_model, &state.force_states);
        let f_dyn = f_states + spec.force_model.d * (deviation - mu * surface_held);
        let cutting = if chip_m <= 0.0 {
            0.0
        } else {
            ((spec.static_force_n + f_dyn) * ratio).max(0.0)
        };
        // Out of the cut: no chip, or a force that would pull the tool in (the tool lifts off:
        // with a dynamic force model that can come before the chip thickness reaches zero).
        let out_of_cut = cutting == 0.0 && spec.static_force_n > 0.0;
        let on_tool = if spec.cutting_force_feedback {
            cutting
        } else {
            (spec.static_force_n * ratio).max(0.0)
        };
        let base = state.step_modes(&spec.modes) + state.spindle_force_n(angle_s);
        let drive = match s.actuator_state {
            Some(k) => state.structure[k],
            None => self.actuator.current[axis],
        };
        let actuator_n = state.hysteresis.apply(drive);
        // Positive force pushes the tool into the workpiece; the cutting force pushes it out.
        // The structure's A already applies -D x_edge continuously: hold +D x_edge here so that
        // the cutting force's feed-through acts as a true stiffness within the step.
        StepForces {
            edge_n: -on_tool + spec.edge_stiffness_n_per_m * x_edge,
            holder_n: base + actuator_n - drive,
            cutting_n: cutting,
            on_tool_n: on_tool,
            base_n: base,
            actuator_n,
            drive_n: drive,
            chip_m,
            out_of_cut,
        }
    }

    /// Records the surface the edge leaves at the end of the step just taken: its position
    /// where it cut, the surface before, one feed deeper, where it was out of the cut.
    fn record_surface(&mut self, axis: usize) {
        let spec = &self.spec.axes[axis];
        let state = &mut self.axes[axis];
        let Some(memory) = state.surface.as_mut() else {
            return;
        };
        let s = &spec.structure;
        let deviation = s.dot(&s.c_edge, &state.structure) - spec.operating_edge_m();
        let rate = s.dot(&s.c_edge_velocity, &state.structure);
        let (before, before_rate) = memory.delayed(1.0);
        let h0 = spec.regeneration.chip_reserve_m;
        let chip = h0 + deviation - spec.regeneration.overlap * before;
        if chip > 0.0 {
            memory.push(deviation, rate);
        } else {
            memory.push(before - h0, before_rate);
        }
    }
}

impl AxisState {
    /// `periods_s`: the spindle's set revolution and its longest.
    fn new(spec: &AxisPlantSpec, seed: u64, axis: u64, periods_s: [f64; 2], step_s: f64) -> Self {
        let [period_s, longest_s] = periods_s;
        let mut mode_rng = ChaCha8Rng::seed_from_u64(seed);
        mode_rng.set_stream(STREAM_MODES + axis);
        let mut probe_rng = ChaCha8Rng::seed_from_u64(seed);
        probe_rng.set_stream(STREAM_PROBE + axis);
        let regenerates = spec.regeneration.overlap > 0.0 && spec.static_force_n > 0.0;
        let mut spindle_rng = ChaCha8Rng::seed_from_u64(seed);
        spindle_rng.set_stream(STREAM_SPINDLE + axis);
        // A stopped spindle has no orders; a turning one starts at a random angle per order.
        let spindle = if period_s > 0.0 {
            spec.spindle_orders
                .iter()
                .map(|o| SpindleTone {
                    omega_rad_s: std::f64::consts::TAU * o.order / period_s,
                    force_n: o.force_n,
                    phase_rad: std::f64::consts::TAU * spindle_rng.random::<f64>(),
                })
                .collect()
        } else {
            Vec::new()
        };
        Self {
            structure: spec.operating_state,
            force_states: [0.0; MAX_FORCE_STATES],
            chip_at_tick_m: 0.0,
            modes: vec![[0.0; 2]; spec.modes.len()],
            mode_rng,
            spindle,
            probe_rng,
            pieces: PieceCache::new(),
            surface: if regenerates {
                SurfaceMemory::new(period_s, longest_s, step_s)
            } else {
                None
            },
            hysteresis: Hysteresis::new(spec.hysteresis_fraction, spec.force_limit_n),
        }
    }

    /// The spindle's orders at the spindle's time `angle_s` (the set speed's time to its
    /// angle), N.
    fn spindle_force_n(&self, angle_s: f64) -> f64 {
        self.spindle
            .iter()
            .map(|o| o.force_n * (o.omega_rad_s * angle_s + o.phase_rad).sin())
            .sum()
    }

    /// One truth step of the base-force resonators; returns their summed force, N.
    fn step_modes(&mut self, modes: &[ModeSpec]) -> f64 {
        let mut force = 0.0;
        for (m, s) in modes.iter().zip(self.modes.iter_mut()) {
            force += m.gain * s[0];
            let e: f64 = self.mode_rng.sample(StandardNormal);
            *s = [
                m.a[0][0] * s[0] + m.a[0][1] * s[1] + m.b[0] * e,
                m.a[1][0] * s[0] + m.a[1][1] * s[1] + m.b[1] * e,
            ];
        }
        force
    }
}

/// One exact step of the structure (matrices `a`, `b` of its length) under the held `inputs`
/// [command, edge force, holder force]; returns true when an end stop (the holder at +/-
/// `stroke_limit_m`) was hit.
fn step_structure(
    s: &StructureSpec,
    a: &[[f64; MAX_STRUCTURE_STATES]; MAX_STRUCTURE_STATES],
    b: &[[f64; MAX_STRUCTURE_STATES]; STRUCTURE_INPUTS],
    inputs: [f64; STRUCTURE_INPUTS],
    x: &mut State,
    stroke_limit_m: f64,
) -> bool {
    let n = s.states;
    let mut next = [0.0; MAX_STRUCTURE_STATES];
    for (i, out) in next.iter_mut().enumerate().take(n) {
        let mut v = 0.0;
        for j in 0..n {
            v += a[i][j] * x[j];
        }
        for (k, u) in inputs.iter().enumerate() {
            v += b[k][i] * u;
        }
        *out = v;
    }
    // The actuator's end stops: an inelastic stop of the holder at +/- half the stroke.
    let hit = next[0].abs() > stroke_limit_m;
    if hit {
        next[0] = next[0].clamp(-stroke_limit_m, stroke_limit_m);
        if next[0] * next[1] > 0.0 {
            next[1] = 0.0;
        }
    }
    *x = next;
    hit
}

/// Section 2's random process: a Gaussian sample mean held for the time one sample takes to pass.
#[derive(Debug, Clone)]
struct HeldHardness {
    spec: MicrohardnessSpec,
    rng: ChaCha8Rng,
    value_hv: f64,
    next_change_s: f64,
}

impl HeldHardness {
    fn new(spec: MicrohardnessSpec, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(STREAM_MICROHARDNESS);
        let mut h = Self {
            spec,
            rng,
            value_hv: spec.mean_hv,
            next_change_s: 0.0,
        };
        h.draw();
        h
    }

    fn draw(&mut self) {
        let z: f64 = self.rng.sample(StandardNormal);
        self.value_hv = self.spec.mean_hv + self.spec.sigma_s_hv * z;
        self.next_change_s += self.spec.hold_s;
    }

    /// Hardness relative to the mean at time `t_s` (the force scales with it: dF/F = dH/H).
    fn ratio_at(&mut self, t_s: f64) -> f64 {
        while t_s >= self.next_change_s {
            self.draw();
        }
        self.value_hv / self.spec.mean_hv
    }
}

fn clamp_force(force_n: f64, limit_n: f64) -> f64 {
    if force_n.is_finite() {
        force_n.clamp(-limit_n, limit_n)
    } else {
        0.0
    }
}

/// C X of the force model (its output without the feed-through).
fn force_model_states_output(fm: &ForceModelSpec, states: &[f64; MAX_FORCE_STATES]) -> f64 {
    fm.c.iter()
        .zip(states.iter())
        .map(|(c, s)| c * s)
        .sum::<f64>()
}

/// X <- A X + B x of the force model.
fn advance_force_model(fm: &ForceModelSpec, states: &mut [f64; MAX_FORCE_STATES], x_m: f64) {
    let n = fm.b.len().min(MAX_FORCE_STATES);
    let mut next = [0.0; MAX_FORCE_STATES];
    for (i, row) in fm.a.iter().take(n).enumerate() {
        next[i] = row
            .iter()
            .zip(states.iter())
            .map(|(a, s)| a * s)
            .sum::<f64>()
            + fm.b[i] * x_m;
    }
    *states = next;
}

/// A probe reading of `x_m`: uniform relative noise (section 5), a Gaussian floor, quantization.
pub(crate) fn probe_reading(spec: &ProbeSpec, x_m: f64, rng: &mut ChaCha8Rng) -> f64 {
    let u: f64 = rng.random::<f64>() * 2.0 - 1.0;
    let z: f64 = rng.sample(StandardNormal);
    let noisy = x_m + spec.relative_noise * u * x_m.abs() + spec.noise_floor_m * z;
    if spec.resolution_m > 0.0 {
        (noisy / spec.resolution_m).round() * spec.resolution_m
    } else {
        noisy
    }
}
