//! Long traces made drawable: runs of finite points, each decimated to the envelope of every
//! pixel column.

/// The polylines to draw for one series: runs of finite points (a non-finite point ends a
/// run), each decimated to [`decimate_min_max`] when its x is non-decreasing and it has
/// more than four points per pixel column. Unsorted runs are drawn in full.
pub fn drawable_runs(
    x: &[f64],
    y: &[f64],
    x_lo: f64,
    x_hi: f64,
    columns: usize,
) -> Vec<Vec<(f64, f64)>> {
    let mut runs = Vec::new();
    let mut current = Vec::new();
    for (&px, &py) in x.iter().zip(y) {
        if px.is_finite() && py.is_finite() {
            current.push((px, py));
        } else if !current.is_empty() {
            runs.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        runs.push(current);
    }
    runs.into_iter()
        .map(|run| {
            let sorted = run.windows(2).all(|w| w[0].0 <= w[1].0);
            if sorted && run.len() > 4 * columns {
                decimate_min_max(&run, x_lo, x_hi, columns)
            } else {
                run
            }
        })
        .collect()
}

/// Keeps, for each of `columns` equal slices of `[x_lo, x_hi]`, the first, minimum,
/// maximum and last point (in their original order, without repeats). The drawn envelope
/// is then exactly that of the full trace. `points` must be sorted by x.
pub fn decimate_min_max(
    points: &[(f64, f64)],
    x_lo: f64,
    x_hi: f64,
    columns: usize,
) -> Vec<(f64, f64)> {
    let columns = columns.max(1);
    let span = x_hi - x_lo;
    let column_of = |x: f64| {
        let c = ((x - x_lo) / span * columns as f64).floor();
        if c.is_finite() {
            c.clamp(0.0, (columns - 1) as f64) as usize
        } else {
            0
        }
    };
    let mut out = Vec::with_capacity(4 * columns + 4);
    let mut start = 0;
    while start < points.len() {
        let col = column_of(points[start].0);
        let mut end = start + 1;
        while end < points.len() && column_of(points[end].0) == col {
            end += 1;
        }
        push_column_extremes(&points[start..end], &mut out);
        start = end;
    }
    out
}

/// Appends the first, min, max and last point of one column's points, in index order.
fn push_column_extremes(column: &[(f64, f64)], out: &mut Vec<(f64, f64)>) {
    let last = column.len() - 1;
    let (mut i_min, mut i_max) = (0, 0);
    for (i, p) in column.iter().enumerate() {
        if p.1 < column[i_min].1 {
            i_min = i;
        }
        if p.1 > column[i_max].1 {
            i_max = i;
        }
    }
    let mut picks = [0, i_min, i_max, last];
    picks.sort_unstable();
    let mut previous = None;
    for i in picks {
        if previous != Some(i) {
            out.push(column[i]);
            previous = Some(i);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_the_envelope_and_bounds_the_count() {
        let n = 1_000_000;
        let x: Vec<f64> = (0..n).map(|i| i as f64 * 1e-5).collect();
        let y: Vec<f64> = x
            .iter()
            .map(|t| {
                (t * 377.0).sin() * (1.0 + t) + if (t - 3.3).abs() < 1e-9 { 50.0 } else { 0.0 }
            })
            .collect();
        let runs = drawable_runs(&x, &y, 0.0, x[n - 1], 1100);
        assert_eq!(runs.len(), 1);
        let kept = &runs[0];
        assert!(kept.len() <= 4 * 1100, "{}", kept.len());
        let max = |v: &mut dyn Iterator<Item = f64>| v.fold(f64::NEG_INFINITY, f64::max);
        let min = |v: &mut dyn Iterator<Item = f64>| v.fold(f64::INFINITY, f64::min);
        assert_eq!(
            max(&mut kept.iter().map(|p| p.1)),
            max(&mut y.iter().copied())
        );
        assert_eq!(
            min(&mut kept.iter().map(|p| p.1)),
            min(&mut y.iter().copied())
        );
        assert!(kept.windows(2).all(|w| w[0].0 <= w[1].0));
        assert_eq!(kept.first(), Some(&(x[0], y[0])));
        assert_eq!(kept.last(), Some(&(x[n - 1], y[n - 1])));
    }

    #[test]
    fn non_finite_points_split_runs() {
        let x = [0.0, 1.0, 2.0, f64::NAN, 4.0, 5.0, 6.0];
        let y = [0.0, 1.0, f64::INFINITY, 3.0, 4.0, 5.0, 6.0];
        let runs = drawable_runs(&x, &y, 0.0, 6.0, 100);
        assert_eq!(
            runs,
            vec![
                vec![(0.0, 0.0), (1.0, 1.0)],
                vec![(4.0, 4.0), (5.0, 5.0), (6.0, 6.0)]
            ]
        );
    }
}
