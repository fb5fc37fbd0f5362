//! Loop timing statistics kept by the control thread without allocating: a histogram of wake-up
//! lateness in 1 us bins, from which p50/p99/max are read once a second and at the end of a run.

/// Lateness above this many microseconds goes into the last bin (its exact maximum is still kept).
pub const HISTOGRAM_US: usize = 5000;

/// Histogram of how late the control thread woke after each deadline.
#[derive(Clone)]
pub struct JitterHistogram {
    bins: Box<[u32; HISTOGRAM_US + 1]>,
    count: u64,
    max_ns: u64,
}

/// Quantiles of one histogram, microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JitterSummary {
    /// Number of ticks measured.
    pub count: u64,
    /// Median lateness, us.
    pub p50_us: f64,
    /// 99th percentile lateness, us.
    pub p99_us: f64,
    /// 99.9th percentile lateness, us.
    pub p999_us: f64,
    /// Largest lateness, us (exact, not binned).
    pub max_us: f64,
}

impl Default for JitterHistogram {
    fn default() -> Self {
        Self::new()
    }
}

impl JitterHistogram {
    /// An empty histogram (allocates once, here).
    pub fn new() -> Self {
        Self {
            bins: Box::new([0; HISTOGRAM_US + 1]),
            count: 0,
            max_ns: 0,
        }
    }

    /// Record one wake-up that came `late_ns` after its deadline. O(1), no allocation.
    pub fn record(&mut self, late_ns: u64) {
        let bin = ((late_ns / 1000) as usize).min(HISTOGRAM_US);
        self.bins[bin] += 1;
        self.count += 1;
        self.max_ns = self.max_ns.max(late_ns);
    }

    /// Add another histogram's counts into this one.
    pub fn merge(&mut self, other: &JitterHistogram) {
        for (a, b) in self.bins.iter_mut().zip(other.bins.iter()) {
            *a += b;
        }
        self.count += other.count;
        self.max_ns = self.max_ns.max(other.max_ns);
    }

    /// Forget everything recorded (start a new window).
    pub fn clear(&mut self) {
        self.bins.fill(0);
        self.count = 0;
        self.max_ns = 0;
    }

    /// p50, p99, p99.9 (upper edge of the bin holding the quantile) and the exact max.
    pub fn summary(&self) -> JitterSummary {
        if self.count == 0 {
            return JitterSummary::default();
        }
        let quantile = |q: f64| -> f64 {
            let rank = (q * self.count as f64).ceil().max(1.0) as u64;
            let mut seen = 0u64;
            for (i, &n) in self.bins.iter().enumerate() {
                seen += u64::from(n);
                if seen >= rank {
                    // The last bin holds everything above the histogram: its edge is the max.
                    let edge = if i == HISTOGRAM_US {
                        f64::INFINITY
                    } else {
                        (i + 1) as f64
                    };
                    return edge.min(self.max_ns as f64 / 1000.0);
                }
            }
            self.max_ns as f64 / 1000.0
        };
        JitterSummary {
            count: self.count,
            p50_us: quantile(0.50),
            p99_us: quantile(0.99),
            p999_us: quantile(0.999),
            max_us: self.max_ns as f64 / 1000.0,
        }
    }
}

/// The late share of the ticks over fixed windows of time, and whether it has crossed a limit:
/// the host was too busy for the loop. Says so once a run.
#[derive(Debug, Clone, Copy)]
pub struct LateWatch {
    window_ns: u64,
    limit_bp: u64,
    start_ns: Option<u64>,
    ticks: u64,
    late: u64,
    said: bool,
}

impl LateWatch {
    /// Windows of `window_ns`, the limit `limit_bp` late ticks per ten thousand.
    pub fn new(window_ns: u64, limit_bp: u64) -> Self {
        LateWatch {
            window_ns,
            limit_bp,
            start_ns: None,
            ticks: 0,
            late: 0,
            said: false,
        }
    }

    /// A tick at `now_ns`, late or not. When it closes a window whose late share is above the
    /// limit, the first time in the run: that share, per ten thousand.
    pub fn tick(&mut self, now_ns: u64, late: bool) -> Option<u64> {
        let start = *self.start_ns.get_or_insert(now_ns);
        self.ticks += 1;
        self.late += u64::from(late);
        if now_ns.saturating_sub(start) < self.window_ns {
            return None;
        }
        let share_bp = self.late * 10_000 / self.ticks;
        let over = self.late * 10_000 > self.limit_bp * self.ticks;
        (self.start_ns, self.ticks, self.late) = (Some(now_ns), 0, 0);
        (over && !std::mem::replace(&mut self.said, true)).then_some(share_bp)
    }
}

/// The loop's timing over the whole run.
#[derive(Debug, Clone, Copy, Default)]
pub struct RunReport {
    /// Ticks run.
    pub ticks: u64,
    /// Ticks the host woke a sample period or more late (their samples were caught up).
    pub late_ticks: u64,
    /// The longest time one tick caught up, ns.
    pub catch_up_max_ns: u64,
    /// Ticks whose own work took a sample period or more.
    pub overruns: u64,
    /// Wake-up lateness over the run.
    pub jitter: JitterSummary,
    /// OSC datagram received -> the sync write carrying its effect written to the port.
    pub command_latency: JitterSummary,
    /// Failed bus transactions.
    pub bus_errors: u64,
    /// Replies that did not come in time.
    pub timeouts: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_a_known_distribution() {
        let mut h = JitterHistogram::new();
        // 1..=1000 us, once each.
        for us in 1..=1000u64 {
            h.record(us * 1000 + 500);
        }
        let s = h.summary();
        assert_eq!(s.count, 1000);
        assert!((s.p50_us - 501.0).abs() <= 1.0, "{s:?}");
        assert!((s.p99_us - 991.0).abs() <= 1.0, "{s:?}");
        assert!((s.max_us - 1000.5).abs() < 1e-9, "{s:?}");
    }

    #[test]
    fn overflow_keeps_the_exact_maximum() {
        let mut h = JitterHistogram::new();
        h.record(3);
        h.record(40_000_000);
        let s = h.summary();
        assert_eq!(s.max_us, 40_000.0);
        assert_eq!(s.p99_us, 40_000.0);
    }

    #[test]
    fn a_late_share_above_the_limit_is_said_once_when_its_window_closes() {
        const S: u64 = 1_000_000_000;
        let mut w = LateWatch::new(10 * S, 100);
        // 1 % exactly over the first window: not above the limit.
        let mut said = Vec::new();
        for k in 0..=10_000u64 {
            if let Some(p) = w.tick(k * S / 1000, k % 100 == 50) {
                said.push(p);
            }
        }
        assert!(said.is_empty(), "{said:?}");
        // 3 % over the next: said, with its share; the window after says nothing more.
        for k in 10_001..=30_000u64 {
            if let Some(p) = w.tick(k * S / 1000, k % 100 < 3) {
                said.push(p);
            }
        }
        assert_eq!(said, [300]);
    }

    #[test]
    fn merge_and_clear() {
        let mut a = JitterHistogram::new();
        let mut b = JitterHistogram::new();
        a.record(10_000);
        b.record(20_000);
        a.merge(&b);
        assert_eq!(a.summary().count, 2);
        assert_eq!(a.summary().max_us, 20.0);
        a.clear();
        assert_eq!(a.summary(), JitterSummary::default());
    }
}
