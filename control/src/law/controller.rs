//! Both axes' laws, sized at run time from the law's matrices but fixed-size inside: the
//! augmented state count selects one of the monomorphized [`AxisLaw`]s.

use super::axis_law::{AxisGains, AxisLaw, AxisOutput, Demand, MAX_STATES};
use lathe_hal::{AXES, Reading};
use nalgebra::{DMatrix, SMatrix, SVector};

/// One axis's law as plain matrices, the way a design hands it over (the design crate produces
/// it; this crate does not know designs). n is the augmented state count.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisLawMatrices {
    /// Axis name ("radial", "tangential"), for errors.
    pub name: &'static str,
    /// The augmented model's A (n x n).
    pub a: DMatrix<f64>,
    /// The augmented model's B (n x 1).
    pub b: DMatrix<f64>,
    /// The regulator gain K_R (1 x n).
    pub regulator_gain: DMatrix<f64>,
    /// The current-estimator Kalman gain M (n x 1).
    pub filter_gain: DMatrix<f64>,
    /// The row of the state giving the cutting-force estimate (1 x n).
    pub cutting_force_row: DMatrix<f64>,
    /// The row of the state giving the disturbance estimate (1 x n).
    pub disturbance_row: DMatrix<f64>,
    /// The proportional gain P, N/m.
    pub proportional_gain_n_per_m: f64,
    /// The actuator's force limit, N.
    pub force_limit_n: f64,
    /// The stroke guard's limit, m.
    pub stroke_limit_m: f64,
}

/// Why a design cannot be turned into a controller.
#[derive(Debug, thiserror::Error)]
pub enum ControlError {
    /// The augmented model is larger than the fixed-size law supports.
    #[error("axis {axis}: {states} augmented states; the controller supports 3 to {MAX_STATES}")]
    UnsupportedSize {
        /// Axis name.
        axis: &'static str,
        /// States in the design.
        states: usize,
    },
    /// A gain or model entry is not finite.
    #[error("axis {axis}: the design's {what} has a non-finite entry")]
    NotFinite {
        /// Axis name.
        axis: &'static str,
        /// Which matrix.
        what: &'static str,
    },
}

macro_rules! axis_controller {
    ($($variant:ident => $n:literal),+ $(,)?) => {
        /// One axis's law, for the augmented state count of its design. The variants are kept
        /// inline (not boxed) on purpose: no pointer chase on the real-time path.
        #[derive(Debug, Clone, PartialEq)]
        #[allow(clippy::large_enum_variant)]
        pub enum AxisController {
            $(
                #[doc = concat!("A law with ", stringify!($n), " states.")]
                $variant(AxisLaw<$n>),
            )+
        }

        impl AxisController {
            /// Builds the law for `axis`.
            pub fn new(axis: &AxisLawMatrices) -> Result<Self, ControlError> {
                match axis.a.nrows() {
                    $($n => Ok(AxisController::$variant(AxisLaw::new(gains::<$n>(axis)?))),)+
                    states => Err(ControlError::UnsupportedSize { axis: axis.name, states }),
                }
            }

            /// One tick (see [`AxisLaw::tick`]).
            #[inline]
            pub fn tick(&mut self, reading: Option<f64>, enabled: bool) -> AxisOutput {
                match self {
                    $(AxisController::$variant(law) => law.tick(reading, enabled),)+
                }
            }

            /// One tick with a given demand (see [`AxisLaw::tick_with`]).
            #[inline]
            pub fn tick_with(&mut self, reading: Option<f64>, demand: Demand) -> AxisOutput {
                match self {
                    $(AxisController::$variant(law) => law.tick_with(reading, demand),)+
                }
            }

            /// Forgets the estimate.
            pub fn reset(&mut self) {
                match self {
                    $(AxisController::$variant(law) => law.reset(),)+
                }
            }
        }
    };
}

axis_controller!(
    S3 => 3, S4 => 4, S5 => 5, S6 => 6, S7 => 7, S8 => 8, S9 => 9, S10 => 10, S11 => 11,
    S12 => 12, S13 => 13, S14 => 14, S15 => 15, S16 => 16, S17 => 17, S18 => 18, S19 => 19,
    S20 => 20, S21 => 21, S22 => 22, S23 => 23, S24 => 24,
);

/// Copies the dynamic matrices into fixed-size ones, refusing non-finite entries.
fn gains<const N: usize>(axis: &AxisLawMatrices) -> Result<AxisGains<N>, ControlError> {
    let finite = |what: &'static str, ok: bool| {
        if ok {
            Ok(())
        } else {
            Err(ControlError::NotFinite {
                axis: axis.name,
                what,
            })
        }
    };
    finite("A", axis.a.iter().all(|x| x.is_finite()))?;
    finite("B", axis.b.iter().all(|x| x.is_finite()))?;
    finite("K_R", axis.regulator_gain.iter().all(|x| x.is_finite()))?;
    finite(
        "Kalman gain",
        axis.filter_gain.iter().all(|x| x.is_finite()),
    )?;
    let cf = &axis.cutting_force_row;
    let dist = &axis.disturbance_row;
    Ok(AxisGains {
        a: SMatrix::<f64, N, N>::from_fn(|i, j| axis.a[(i, j)]),
        b: SVector::<f64, N>::from_fn(|i, _| axis.b[(i, 0)]),
        k: SVector::<f64, N>::from_fn(|i, _| axis.regulator_gain[(0, i)]),
        m: SVector::<f64, N>::from_fn(|i, _| axis.filter_gain[(i, 0)]),
        cutting_force_row: SVector::<f64, N>::from_fn(|i, _| cf[(0, i)]),
        disturbance_row: SVector::<f64, N>::from_fn(|i, _| dist[(0, i)]),
        proportional_gain_n_per_m: axis.proportional_gain_n_per_m,
        force_limit_n: axis.force_limit_n,
        stroke_limit_m: axis.stroke_limit_m,
    })
}

/// The controller of both axes.
#[derive(Debug, Clone, PartialEq)]
pub struct Controller {
    axes: [AxisController; AXES],
}

impl Controller {
    /// Builds both axes' laws (radial, tangential) from their matrices.
    pub fn new(axes: &[AxisLawMatrices; AXES]) -> Result<Self, ControlError> {
        let [r, t] = axes;
        Ok(Self {
            axes: [AxisController::new(r)?, AxisController::new(t)?],
        })
    }

    /// One tick of both axes. A reading that is not fresh, or flagged by the device, is not used
    /// for the measurement update. `enabled` false commands zero force (faulted or passive).
    #[inline]
    pub fn tick(&mut self, reading: &Reading, enabled: bool, out: &mut [AxisOutput; AXES]) {
        let demand = if enabled { Demand::Law } else { Demand::Zero };
        self.tick_with(reading, [demand; AXES], out);
    }

    /// One tick of both axes with per-axis demands (see [`AxisLaw::tick_with`]).
    #[inline]
    pub fn tick_with(
        &mut self,
        reading: &Reading,
        demands: [Demand; AXES],
        out: &mut [AxisOutput; AXES],
    ) {
        for (i, ((law, o), demand)) in self
            .axes
            .iter_mut()
            .zip(out.iter_mut())
            .zip(demands)
            .enumerate()
        {
            let r = &reading.axes[i];
            let y = (r.fresh && !r.device_fault).then_some(r.displacement_m);
            *o = law.tick_with(y, demand);
        }
    }

    /// One axis's law (benchmarks, tests).
    pub fn axis_mut(&mut self, index: usize) -> Option<&mut AxisController> {
        self.axes.get_mut(index)
    }

    /// Forgets both estimates.
    pub fn reset(&mut self) {
        self.axes.iter_mut().for_each(AxisController::reset);
    }
}
