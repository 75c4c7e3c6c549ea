//! The recommended spindle speed: the nearest speed to the current one at which the controlled
//! tool's chatter-free depth (the lower of the two axes, from the stability lobes of the
//! gateway's configuration and design model) is at least [`DEPTH_MARGIN`] times the configured
//! depth of cut. The app computes the lobes once at start and hands them over as a
//! [`SpeedTable`] (plain data: this crate does not depend on the design crate).

/// The depth limit a recommended speed must reach, as a multiple of the configured depth.
pub const DEPTH_MARGIN: f64 = 1.5;

/// The controlled depth limit over spindle speed, both axes combined.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SpeedTable {
    /// The speeds, rev/min (any order).
    pub spindle_speed_rpm: Vec<f64>,
    /// At each speed, the lower of the two axes' controlled depth limits, mm (NaN: unknown).
    pub depth_limit_mm: Vec<f64>,
    /// `cutting.depth_of_cut_mm`, mm.
    pub depth_of_cut_mm: f64,
}

/// A recommended speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Recommendation {
    /// The speed, rev/min.
    pub spindle_speed_rpm: f64,
    /// The controlled depth limit there (lower of the two axes), mm.
    pub depth_limit_mm: f64,
}

impl SpeedTable {
    /// The table of per-axis limits on one speed grid: at each speed the lower of the axes'
    /// limits (NaN where any is NaN). Axes whose grid is not `speeds`' length are cut to the
    /// shortest.
    pub fn from_axes(speeds_rpm: &[f64], axes_mm: &[&[f64]], depth_of_cut_mm: f64) -> Self {
        let n = axes_mm
            .iter()
            .map(|a| a.len())
            .fold(speeds_rpm.len(), usize::min);
        let depth_limit_mm = (0..n)
            .map(|i| {
                axes_mm.iter().map(|a| a[i]).fold(f64::INFINITY, |m, b| {
                    if m.is_nan() || b.is_nan() {
                        f64::NAN
                    } else {
                        m.min(b)
                    }
                })
            })
            .collect();
        Self {
            spindle_speed_rpm: speeds_rpm[..n].to_vec(),
            depth_limit_mm,
            depth_of_cut_mm,
        }
    }

    /// The speed nearest to `current_rpm` whose limit is at least [`DEPTH_MARGIN`] x the
    /// configured depth (the current one itself when it qualifies on the grid); of two equally
    /// near, the one with the larger limit, then the slower. `None` when no speed qualifies, the
    /// depth is not positive or `current_rpm` is not a number.
    pub fn recommend(&self, current_rpm: f64) -> Option<Recommendation> {
        if !current_rpm.is_finite() || self.depth_of_cut_mm.is_nan() || self.depth_of_cut_mm <= 0.0
        {
            return None;
        }
        let needed = DEPTH_MARGIN * self.depth_of_cut_mm;
        self.spindle_speed_rpm
            .iter()
            .zip(&self.depth_limit_mm)
            .filter(|&(s, b)| s.is_finite() && *b >= needed)
            .map(|(&s, &b)| Recommendation {
                spindle_speed_rpm: s,
                depth_limit_mm: b,
            })
            .min_by(|a, b| {
                let da = (a.spindle_speed_rpm - current_rpm).abs();
                let db = (b.spindle_speed_rpm - current_rpm).abs();
                da.total_cmp(&db)
                    .then(b.depth_limit_mm.total_cmp(&a.depth_limit_mm))
                    .then(a.spindle_speed_rpm.total_cmp(&b.spindle_speed_rpm))
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Speeds 1000..=5000 by 500; depth 0.4 mm: a speed qualifies at 0.6 mm or more.
    fn table(limits: [f64; 9]) -> SpeedTable {
        let speeds: Vec<f64> = (0..9).map(|i| 1000.0 + 500.0 * f64::from(i)).collect();
        SpeedTable {
            spindle_speed_rpm: speeds,
            depth_limit_mm: limits.to_vec(),
            depth_of_cut_mm: 0.4,
        }
    }

    fn speed(t: &SpeedTable, current: f64) -> Option<f64> {
        t.recommend(current).map(|r| r.spindle_speed_rpm)
    }

    #[test]
    fn the_nearest_speed_with_the_margin() {
        //            1000 1500 2000 2500 3000 3500 4000 4500 5000
        let t = table([0.9, 0.3, 0.5, 0.59, 0.3, 0.61, 0.2, 0.7, 1.0]);
        // 2200: 2000 (0.5) and 2500 (0.59, short of 0.6 by a hair) fail; 1000 is 1200 away,
        // 3500 1300 away.
        assert_eq!(speed(&t, 2200.0), Some(1000.0));
        assert_eq!(speed(&t, 2300.0), Some(3500.0));
        let r = t.recommend(3400.0).unwrap();
        assert_eq!(r.spindle_speed_rpm, 3500.0);
        assert_eq!(r.depth_limit_mm, 0.61);
        // A qualifying speed on the grid is its own recommendation.
        assert_eq!(speed(&t, 4500.0), Some(4500.0));
        // Beyond the grid: its nearest qualifying end.
        assert_eq!(speed(&t, 9000.0), Some(5000.0));
        assert_eq!(speed(&t, 0.0), Some(1000.0));
        // Between two grid points, both qualifying: the nearer.
        assert_eq!(speed(&t, 4800.0), Some(5000.0));
    }

    #[test]
    fn equally_near_takes_the_larger_limit_then_the_slower() {
        let t = table([0.3, 0.3, 0.7, 0.3, 0.8, 0.3, 0.7, 0.3, 0.3]);
        // 2500: 2000 (0.7) and 3000 (0.8) are 500 away: the larger limit.
        assert_eq!(speed(&t, 2500.0), Some(3000.0));
        // 3500: 3000 (0.8) and 4000 (0.7): 3000.
        assert_eq!(speed(&t, 3500.0), Some(3000.0));
        let t = table([0.3, 0.3, 0.7, 0.3, 0.3, 0.3, 0.7, 0.3, 0.3]);
        assert_eq!(speed(&t, 3000.0), Some(2000.0), "a tie: the slower");
    }

    #[test]
    fn none_when_nothing_qualifies_or_the_input_is_unusable() {
        let t = table([0.3, f64::NAN, 0.5, 0.1, 0.0, 0.2, 0.59, 0.3, 0.3]);
        assert_eq!(t.recommend(2200.0), None);
        let t = table([0.3, 0.3, 0.7, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3]);
        assert_eq!(t.recommend(f64::NAN), None);
        let mut zero_depth = t.clone();
        zero_depth.depth_of_cut_mm = 0.0;
        assert_eq!(zero_depth.recommend(2200.0), None);
        assert_eq!(SpeedTable::default().recommend(2200.0), None);
    }

    #[test]
    fn the_table_takes_the_lower_axis() {
        let t = SpeedTable::from_axes(
            &[1000.0, 2000.0, 3000.0],
            &[&[0.9, 0.5, f64::NAN], &[0.7, 0.8, 1.0]],
            0.4,
        );
        assert_eq!(t.depth_limit_mm[..2], [0.7, 0.5]);
        assert!(t.depth_limit_mm[2].is_nan());
        assert_eq!(
            t.recommend(2000.0).map(|r| r.spindle_speed_rpm),
            Some(1000.0)
        );
        let short = SpeedTable::from_axes(&[1000.0, 2000.0], &[&[0.9], &[0.7, 0.8]], 0.4);
        assert_eq!(short.spindle_speed_rpm, vec![1000.0]);
    }
}
