//! A fixed-size latency histogram: recording is a few integer operations, never allocates.
//! Buckets are log-linear: exact below 32 ns, then 32 buckets per power of two (relative
//! width at most 1/32, 3 %), up to about 2^37 ns = 137 s.

/// Sub-buckets per power of two (relative resolution 1/32).
const SUB_BITS: u32 = 5;
const SUB: usize = 1 << SUB_BITS;
/// Powers of two covered above the linear range: up to 2^(SUB_BITS + OCTAVES) ns.
const OCTAVES: usize = 32;
const BUCKETS: usize = SUB * (OCTAVES + 1);

/// Percentiles of a histogram, in microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Percentiles {
    /// Median, us.
    pub p50: f64,
    /// 99th percentile, us.
    pub p99: f64,
    /// 99.9th percentile, us.
    pub p999: f64,
    /// Largest value recorded (exact), us.
    pub max: f64,
    /// Mean, us.
    pub mean: f64,
    /// Values recorded.
    pub count: u64,
}

/// Counts of durations in nanoseconds.
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    counts: Box<[u64; BUCKETS]>,
    count: u64,
    sum_ns: u128,
    max_ns: u64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self::new()
    }
}

impl LatencyHistogram {
    /// An empty histogram (allocates its buckets once, here).
    pub fn new() -> Self {
        Self {
            counts: Box::new([0; BUCKETS]),
            count: 0,
            sum_ns: 0,
            max_ns: 0,
        }
    }

    /// Bucket index of `ns`: linear below 2^SUB_BITS, then SUB buckets per octave.
    fn bucket_of(ns: u64) -> usize {
        if ns < SUB as u64 {
            return ns as usize;
        }
        let octave = (63 - ns.leading_zeros()) - SUB_BITS; // ns >= 2^SUB_BITS
        let sub = (ns >> octave) as usize - SUB; // top SUB_BITS+1 bits minus the leading one
        (SUB * (octave as usize + 1) + sub).min(BUCKETS - 1)
    }

    /// The lower bound (ns) of bucket `index`.
    fn bucket_low(index: usize) -> u64 {
        if index < SUB {
            return index as u64;
        }
        let octave = (index / SUB - 1) as u32;
        let sub = (index % SUB) as u64;
        (SUB as u64 + sub) << octave
    }

    /// Records one duration. Constant time, no allocation.
    #[inline]
    pub fn record(&mut self, ns: u64) {
        self.counts[Self::bucket_of(ns)] += 1;
        self.count += 1;
        self.sum_ns += u128::from(ns);
        self.max_ns = self.max_ns.max(ns);
    }

    /// Number of values recorded.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The value (ns) below which a fraction `q` of the records lie (bucket midpoint; at most
    /// 3 % above the true value), or 0 when empty.
    pub fn quantile_ns(&self, q: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (i, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                let lo = Self::bucket_low(i);
                let hi = Self::bucket_low(i + 1).max(lo + 1);
                return ((lo + hi) / 2).min(self.max_ns);
            }
        }
        self.max_ns
    }

    /// p50, p99, p99.9, max and mean in microseconds.
    pub fn percentiles_us(&self) -> Percentiles {
        let us = |ns: u64| ns as f64 / 1000.0;
        Percentiles {
            p50: us(self.quantile_ns(0.5)),
            p99: us(self.quantile_ns(0.99)),
            p999: us(self.quantile_ns(0.999)),
            max: us(self.max_ns),
            mean: if self.count == 0 {
                0.0
            } else {
                self.sum_ns as f64 / self.count as f64 / 1000.0
            },
            count: self.count,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_are_contiguous_and_ordered() {
        for i in 0..BUCKETS - 1 {
            let lo = LatencyHistogram::bucket_low(i);
            assert_eq!(LatencyHistogram::bucket_of(lo), i, "bucket {i} low {lo}");
            assert!(LatencyHistogram::bucket_low(i + 1) > lo);
        }
    }

    #[test]
    fn quantiles_within_resolution() {
        let mut h = LatencyHistogram::new();
        for ns in 1..=100_000u64 {
            h.record(ns);
        }
        for q in [0.5, 0.99, 0.999] {
            let exact = q * 100_000.0;
            let got = h.quantile_ns(q) as f64;
            assert!(
                (got - exact).abs() / exact < 0.035,
                "q {q}: {got} vs {exact}"
            );
        }
        assert_eq!(h.percentiles_us().max, 100.0);
    }

    #[test]
    fn empty_histogram_reports_zero() {
        assert_eq!(
            LatencyHistogram::new().percentiles_us(),
            Percentiles::default()
        );
    }
}
