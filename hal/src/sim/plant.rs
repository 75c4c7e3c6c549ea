//! The truth plant: the tool-actuator dynamics integrated exactly over piecewise-constant forces,
//! the cutting force (static + dynamic model + microhardness), the machine-structure base force
//! and the probe. Stepping never allocates.

use super::spec::{
    AxisPlantSpec, ForceModelSpec, MicrohardnessSpec, ModeSpec, ProbeSpec, SimPlantSpec,
};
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

/// What happened on one axis during the last tick (for traces and studies; not visible to the
/// controller).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxisTruth {
    /// True tool displacement at the start of the tick (the sampling instant), m.
    pub displacement_m: f64,
    /// True tool velocity at the start of the tick, m/s.
    pub velocity_m_s: f64,
    /// Actuator force (after the amplifier's limit), mean over the tick, N.
    pub actuator_force_n: f64,
    /// Cutting force (static + dynamic, scaled by the hardness), mean over the tick, N.
    pub cutting_force_n: f64,
    /// The part of it that acted on the tool, N.
    pub cutting_force_on_tool_n: f64,
    /// Base force from the machine structure, mean over the tick, N.
    pub base_force_n: f64,
    /// Mean of the displacement over the tick's truth steps (at each step's start), m.
    pub substep_mean_m: f64,
    /// Mean square of the same, m^2 (with the mean: the motion between samples).
    pub substep_mean_square_m2: f64,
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

/// A small cache of exact ZOH discretizations of one axis's tool for step lengths other than
/// the truth step (the pieces of a step that a command splits).
#[derive(Debug, Clone)]
struct PieceCache {
    entries: [(u64, [[f64; 2]; 2], [f64; 2]); 4],
    next: usize,
}

impl PieceCache {
    fn new() -> Self {
        Self {
            entries: [(u64::MAX, [[0.0; 2]; 2], [0.0; 2]); 4],
            next: 0,
        }
    }

    fn get(&mut self, spec: &AxisPlantSpec, h_s: f64) -> ([[f64; 2]; 2], [f64; 2]) {
        let key = h_s.to_bits();
        if let Some(e) = self.entries.iter().find(|e| e.0 == key) {
            return (e.1, e.2);
        }
        let (a, b) = zoh2(&spec.tool_a_c, &spec.tool_b_c, h_s);
        self.entries[self.next] = (key, a, b);
        self.next = (self.next + 1) % self.entries.len();
        (a, b)
    }
}

/// The state of both axes and the random sources.
#[derive(Debug, Clone)]
pub struct SimPlant {
    spec: SimPlantSpec,
    axes: [AxisState; AXES],
    hardness: HeldHardness,
    actuator: ActuatorSchedule,
    tick: u64,
    substep_s: f64,
    last: [AxisTruth; AXES],
}

#[derive(Debug, Clone)]
struct AxisState {
    tool: [f64; 2],
    force_states: [f64; MAX_FORCE_STATES],
    modes: Vec<[f64; 2]>,
    mode_rng: ChaCha8Rng,
    probe_rng: ChaCha8Rng,
    pieces: PieceCache,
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

/// What the forces other than the actuator's do over one truth step, per axis.
#[derive(Debug, Clone, Copy, Default)]
struct StepForces {
    /// Held over the step on top of the actuator force, N.
    held_n: f64,
    cutting_n: f64,
    on_tool_n: f64,
    base_n: f64,
}

impl SimPlant {
    /// A plant cutting at rest at its operating point (the static deflection under the static
    /// cutting force, so a run starts in steady cutting), random sources seeded from `spec.seed`.
    pub fn new(spec: SimPlantSpec) -> Self {
        let axes = std::array::from_fn(|i| AxisState::new(&spec.axes[i], spec.seed, i as u64));
        let hardness = HeldHardness::new(spec.microhardness, spec.seed);
        let substep_s = spec.tick_s / f64::from(spec.oversample.clamp(1, MAX_OVERSAMPLE));
        Self {
            spec,
            axes,
            hardness,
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

    /// True tool displacement now, m.
    pub fn displacement_m(&self, axis: usize) -> f64 {
        self.axes[axis].tool[0]
    }

    /// The force the amplifier outputs now (the last command whose instant has come), N.
    pub fn actuator_force_n(&self) -> [f64; AXES] {
        self.actuator.current
    }

    /// Commands that found the queue full and were applied early (should stay 0).
    pub fn schedule_overflows(&self) -> u64 {
        self.actuator.overflows
    }

    /// The probe's reading of the current displacement (draws from the probe's noise stream).
    pub fn probe(&mut self, axis: usize) -> AxisReading {
        let spec = self.spec.axes[axis].probe;
        let state = &mut self.axes[axis];
        let value = probe_reading(&spec, state.tool[0], &mut state.probe_rng);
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
        let h = self.substep_s;
        // The time within which two instants count as the same (rounding of t_k + delay).
        let eps = 1e-9 * h;
        let mut truth: [AxisTruth; AXES] = std::array::from_fn(|i| AxisTruth {
            displacement_m: self.axes[i].tool[0],
            velocity_m_s: self.axes[i].tool[1],
            ..AxisTruth::default()
        });
        for sub in 0..n_sub {
            let t_start = t0 + f64::from(sub) * h;
            let t_end = t_start + h;
            // Both axes cut the same material: one hardness per truth step, shared.
            let ratio = self.hardness.ratio_at(t_start);
            let forces: [StepForces; AXES] = std::array::from_fn(|i| self.step_forces(i, ratio));
            for (i, f) in forces.iter().enumerate() {
                let x = self.axes[i].tool[0];
                truth[i].substep_mean_m += x;
                truth[i].substep_mean_square_m2 += x * x;
                truth[i].cutting_force_n += f.cutting_n;
                truth[i].cutting_force_on_tool_n += f.on_tool_n;
                truth[i].base_force_n += f.base_n;
            }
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
                    let applied = self.actuator.current[i];
                    let spec = &self.spec.axes[i];
                    let state = &mut self.axes[i];
                    let (a, b) = if whole {
                        (spec.tool_a, spec.tool_b)
                    } else {
                        state.pieces.get(spec, piece_end - cursor)
                    };
                    truth[i].at_end_stop |=
                        state.step_tool(&a, &b, spec.stroke_limit_m, applied + f.held_n);
                    truth[i].actuator_force_n += applied * (piece_end - cursor);
                }
                if piece_end >= t_end {
                    break;
                }
                cursor = piece_end;
            }
        }
        let inv = 1.0 / f64::from(n_sub);
        for (i, t) in truth.iter_mut().enumerate() {
            t.actuator_force_n /= self.spec.tick_s;
            t.cutting_force_n *= inv;
            t.cutting_force_on_tool_n *= inv;
            t.base_force_n *= inv;
            t.substep_mean_m *= inv;
            t.substep_mean_square_m2 *= inv;
            // The force model's states change once per tick (its sample rate), driven by the
            // displacement at the tick's start about the operating point, as identified.
            let spec = &self.spec.axes[i];
            let deviation = t.displacement_m - spec.operating_point_m;
            advance_force_model(&spec.force_model, &mut self.axes[i].force_states, deviation);
        }
        self.last = truth;
        self.tick += 1;
    }

    /// The forces of one truth step besides the actuator's, at the step's start: the cutting
    /// force (static + dynamic, scaled by the hardness `ratio`, never pulling the tool into the
    /// cut), the base force of the machine modes, and the stiffness the tool matrices carry.
    fn step_forces(&mut self, axis: usize, ratio: f64) -> StepForces {
        let spec = &self.spec.axes[axis];
        let state = &mut self.axes[axis];
        let x = state.tool[0];
        let f_states = force_model_states_output(&spec.force_model, &state.force_states);
        let f_dyn = f_states + spec.force_model.d * (x - spec.operating_point_m);
        let cutting = ((spec.static_force_n + f_dyn) * ratio).max(0.0);
        let on_tool = if spec.cutting_force_feedback {
            cutting
        } else {
            (spec.static_force_n * ratio).max(0.0)
        };
        let base = state.step_modes(&spec.modes);
        // Positive force pushes the tool into the workpiece; the cutting force pushes it out.
        // The tool matrices already apply -D x continuously: hold +D x here so that the
        // cutting force's feed-through acts as a true stiffness within the step.
        StepForces {
            held_n: -on_tool + base + spec.stiffness_in_tool_n_per_m * x,
            cutting_n: cutting,
            on_tool_n: on_tool,
            base_n: base,
        }
    }
}

impl AxisState {
    fn new(spec: &AxisPlantSpec, seed: u64, axis: u64) -> Self {
        let mut mode_rng = ChaCha8Rng::seed_from_u64(seed);
        mode_rng.set_stream(STREAM_MODES + axis);
        let mut probe_rng = ChaCha8Rng::seed_from_u64(seed);
        probe_rng.set_stream(STREAM_PROBE + axis);
        Self {
            tool: [spec.operating_point_m, 0.0],
            force_states: [0.0; MAX_FORCE_STATES],
            modes: vec![[0.0; 2]; spec.modes.len()],
            mode_rng,
            probe_rng,
            pieces: PieceCache::new(),
        }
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

    /// One exact step of the tool (matrices `a`, `b` of its length) under `force_n`; returns
    /// true when an end stop (at +/- `stroke_limit_m`) was hit.
    fn step_tool(
        &mut self,
        a: &[[f64; 2]; 2],
        b: &[f64; 2],
        stroke_limit_m: f64,
        force_n: f64,
    ) -> bool {
        let [x, v] = self.tool;
        let mut next = [
            a[0][0] * x + a[0][1] * v + b[0] * force_n,
            a[1][0] * x + a[1][1] * v + b[1] * force_n,
        ];
        // The actuator's end stops: an inelastic stop at +/- half the stroke.
        let limit = stroke_limit_m;
        let hit = next[0].abs() > limit;
        if hit {
            next[0] = next[0].clamp(-limit, limit);
            if next[0] * next[1] > 0.0 {
                next[1] = 0.0;
            }
        }
        self.tool = next;
        hit
    }
}

fn clamp_force(force_n: f64, limit_n: f64) -> f64 {
    if force_n.is_finite() {
        force_n.clamp(-limit_n, limit_n)
    } else {
        0.0
    }
}

/// Exact zero-order hold of x' = A x + B u over `h_s`, without allocating: the exponential of
/// [[A, B], [0, 0]] h by scaling and squaring of a Taylor series, on the velocity scaled by
/// sqrt(|a10 / a01|) (for the tool, its natural frequency) so that the matrix is balanced.
pub fn zoh2(a: &[[f64; 2]; 2], b: &[f64; 2], h_s: f64) -> ([[f64; 2]; 2], [f64; 2]) {
    let s = if a[0][1] != 0.0 && a[1][0] != 0.0 {
        (a[1][0] / a[0][1]).abs().sqrt()
    } else {
        1.0
    };
    // Balanced: x_hat = [x, v / s].
    let m = [
        [a[0][0] * h_s, a[0][1] * s * h_s, b[0] * h_s],
        [a[1][0] / s * h_s, a[1][1] * h_s, b[1] / s * h_s],
        [0.0, 0.0, 0.0],
    ];
    let e = expm3(m);
    (
        [[e[0][0], e[0][1] / s], [e[1][0] * s, e[1][1]]],
        [e[0][2], e[1][2] * s],
    )
}

/// e^M for a 3 x 3 matrix: scale by 2^-j to a norm below 1/4, Taylor to degree 14 (error below
/// 1e-20 relative), square j times.
fn expm3(m: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let norm = m
        .iter()
        .map(|r| r.iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let mut squarings = 0;
    let mut scale = 1.0;
    while norm * scale > 0.25 && squarings < 60 {
        scale *= 0.5;
        squarings += 1;
    }
    let ms = m.map(|r| r.map(|x| x * scale));
    let mut sum = IDENTITY3;
    let mut term = IDENTITY3;
    for k in 1..=14 {
        term = mul3(&term, &ms).map(|r| r.map(|x| x / f64::from(k)));
        for i in 0..3 {
            for j in 0..3 {
                sum[i][j] += term[i][j];
            }
        }
    }
    for _ in 0..squarings {
        sum = mul3(&sum, &sum);
    }
    sum
}

const IDENTITY3: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

fn mul3(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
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
