//! A lock-free latency histogram: the loop thread records with relaxed
//! atomic increments (no lock, no allocation); readers compute percentiles
//! from a snapshot at any time.
//!
//! Buckets are log-linear in microseconds: exact below 64 us, then 32
//! sub-buckets per power of two (relative error under 3.2 %), up to 2^32 us.

use std::sync::atomic::{AtomicU64, Ordering};

const LINEAR: u64 = 64;
const SUB: u64 = 32;
const GROUPS: usize = 27; // 2^6 .. 2^32 us
const BUCKETS: usize = LINEAR as usize + GROUPS * SUB as usize;

/// The histogram.
#[derive(Debug)]
pub struct LatencyHistogram {
    counts: Box<[AtomicU64]>,
    max_us: AtomicU64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self { counts: (0..BUCKETS).map(|_| AtomicU64::new(0)).collect(), max_us: AtomicU64::new(0) }
    }
}

fn index(us: u64) -> usize {
    if us < LINEAR {
        return us as usize;
    }
    let exp = 63 - us.leading_zeros() as u64; // >= 6
    let group = (exp - 6) as usize;
    if group >= GROUPS {
        return BUCKETS - 1;
    }
    let sub = (us >> (exp - 5)) & (SUB - 1);
    LINEAR as usize + group * SUB as usize + sub as usize
}

/// The lowest value of a bucket.
fn value(i: usize) -> u64 {
    if i < LINEAR as usize {
        return i as u64;
    }
    let group = (i - LINEAR as usize) / SUB as usize;
    let sub = ((i - LINEAR as usize) % SUB as usize) as u64;
    let exp = group as u64 + 6;
    (1u64 << exp) + (sub << (exp - 5))
}

impl LatencyHistogram {
    /// Records one value (us). Wait-free.
    #[inline]
    pub fn record(&self, us: u64) {
        self.counts[index(us)].fetch_add(1, Ordering::Relaxed);
        self.max_us.fetch_max(us, Ordering::Relaxed);
    }

    /// Number of values.
    pub fn count(&self) -> u64 {
        self.counts.iter().map(|c| c.load(Ordering::Relaxed)).sum()
    }

    /// The largest value (us).
    pub fn max(&self) -> u64 {
        self.max_us.load(Ordering::Relaxed)
    }

    /// The value at quantile `q` in [0, 1] (us; bucket's lower edge).
    pub fn quantile(&self, q: f64) -> u64 {
        let snapshot: Vec<u64> = self.counts.iter().map(|c| c.load(Ordering::Relaxed)).collect();
        let total: u64 = snapshot.iter().sum();
        if total == 0 {
            return 0;
        }
        let rank = ((q.clamp(0.0, 1.0) * total as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (i, &c) in snapshot.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return value(i);
            }
        }
        self.max()
    }

    /// Bucket lower edges and counts of the non-empty buckets (for /metrics).
    pub fn buckets(&self) -> Vec<(u64, u64)> {
        self.counts.iter().enumerate().map(|(i, c)| (value(i), c.load(Ordering::Relaxed))).filter(|&(_, c)| c > 0).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_within_bucket_error() {
        let h = LatencyHistogram::default();
        for us in 1..=10_000u64 {
            h.record(us);
        }
        assert_eq!(h.count(), 10_000);
        for (q, exact) in [(0.5, 5000.0), (0.99, 9900.0), (0.001, 10.0)] {
            let got = h.quantile(q) as f64;
            assert!((got - exact).abs() / exact < 0.04, "q {q}: {got} vs {exact}");
        }
        assert_eq!(h.max(), 10_000);
        for us in [0, 63, 64, 65, 1000, 123_456, u64::MAX / 2] {
            let v = value(index(us));
            assert!(v <= us && (us < 64 || us - v <= us / 32 + 1) || index(us) == BUCKETS - 1, "{us} -> {v}");
        }
    }
}
