//! What the controller can take: the checks that refuse, before fitting and after
//! linearizing, a force model that `--out` could not write.

use crate::config::MAX_FORCE_MODEL_STATES;
use crate::identify::{FitOptions, ForceModel, IdentifyError, LinearModel, ModelKind};

/// States that the eq. 28 realization of `kind` fitted with `opts` will have: the companion
/// form of `A(q) f = B(q) x` needs `max(na, largest input lag)` (at least 1) for the
/// input-output models, and `--states` for the state-space model.
pub fn predicted_states(kind: ModelKind, opts: &FitOptions) -> usize {
    match kind {
        ModelKind::Ss => opts.states,
        ModelKind::Arx | ModelKind::Narx | ModelKind::Hw => opts.orders.max_lag().max(1),
    }
}

/// What to change when a model is too large for the controller.
fn states_hint(kind: ModelKind) -> String {
    match kind {
        ModelKind::Ss => format!("lower --states to at most {MAX_FORCE_MODEL_STATES}"),
        ModelKind::Arx | ModelKind::Narx | ModelKind::Hw => format!(
            "lower the orders: the model has max(na, nk + nb - 1, largest --input-lags) states, \
             at most {MAX_FORCE_MODEL_STATES} (the paper's --na 4 --nb 4 --nk 0 give 4); input \
             lags at the spindle period (a regenerative record, `experiment --overlap` > 0) give \
             a model the controller cannot take without a model reduction, which this command \
             does not do; without --out such a model is fitted and reported only"
        ),
    }
}

/// Refuses, before any fitting, orders whose model could not be written with `--out`.
pub fn check_orders_for_controller(
    kind: ModelKind,
    opts: &FitOptions,
) -> Result<(), IdentifyError> {
    let states = predicted_states(kind, opts);
    if states > MAX_FORCE_MODEL_STATES {
        let lags = opts.orders.input_lags();
        return Err(IdentifyError::TooManyStates {
            model: match kind {
                ModelKind::Ss => format!("ss with --states {}", opts.states),
                _ => format!(
                    "{kind} with na = {}, nb = {}, nk = {}, input lags {}",
                    opts.orders.na,
                    opts.orders.nb,
                    opts.orders.nk,
                    lag_groups(&lags)
                        .iter()
                        .map(|g| format!("{}..={}", g.start(), g.end()))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            },
            states,
            limit: MAX_FORCE_MODEL_STATES,
            hint: states_hint(kind),
        });
    }
    Ok(())
}

/// Refuses a linearized model the configuration check would refuse: more than
/// [`MAX_FORCE_MODEL_STATES`] states, or a pole on or outside the unit circle (the same
/// eigenvalue test on the same matrix as the check).
pub fn check_linear_for_controller(
    model: &dyn ForceModel,
    linear: &LinearModel,
) -> Result<(), IdentifyError> {
    if linear.order() > MAX_FORCE_MODEL_STATES {
        return Err(IdentifyError::TooManyStates {
            model: model.describe(),
            states: linear.order(),
            limit: MAX_FORCE_MODEL_STATES,
            hint: states_hint(model.kind()),
        });
    }
    let radius = linear
        .poles()
        .iter()
        .map(|p| p.norm())
        .fold(0.0_f64, f64::max);
    if radius.is_nan() || radius >= 1.0 {
        return Err(IdentifyError::UnstableModel {
            model: model.describe(),
            pole_modulus: radius,
        });
    }
    Ok(())
}

/// Contiguous runs of lags, e.g. `[0,1,2,3,271,272]` -> `0..=3, 271..=272`.
pub(super) fn lag_groups(lags: &[usize]) -> Vec<std::ops::RangeInclusive<usize>> {
    let mut groups = Vec::new();
    let mut iter = lags.iter().copied();
    let Some(mut start) = iter.next() else {
        return groups;
    };
    let mut end = start;
    for l in iter {
        if l == end + 1 {
            end = l;
        } else {
            groups.push(start..=end);
            start = l;
            end = l;
        }
    }
    groups.push(start..=end);
    groups
}
