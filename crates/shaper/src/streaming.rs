//! The sampled shaper of the control loop: one `step` per tick, cost proportional to the number of
//! impulses (not to the shaper's duration), live redesign and enable/disable without a jump.
//!
//! # Sampling
//! An impulse at `t` lands between samples `floor(t * rate)` and the next; it is split between the
//! two. [`Split::Linear`] splits in proportion to the distance (exact for a DC input and close at
//! low frequency); [`Split::PoleMatched`] (Murphy & Watanabe's digital shaper) chooses the two
//! weights so that the pair has the same complex response at the design mode as the impulse it
//! replaces, which keeps `V = 0` at the design point after sampling.
//!
//! # Live change by superposition, with a hand-over ramp
//! A change of design at sample `c` does not swap the taps (that jumps the output by 20-40 normal
//! steps). The old design keeps shaping what was commanded before the change, the new design shapes
//! the increments after it; each has unit DC gain, so the output is continuous and ends exactly on
//! the reference. A plain cut at `c` still makes the output catch up the difference in group delay
//! in a few tens of ms (1.28 times the largest reference step and 0.20 % residual in the test of a
//! mid-move ZVD change 8.5 -> 9.62 rad/s), so the increments are handed over on a ramp instead:
//! increment `m` goes to the new design with the share `beta = (m - c + 1) / L` (capped at 1), to
//! the old one with `1 - beta`, over `L` = the longer of the two durations, and at least 5 times
//! the change in group delay (so that disabling mid-move spreads its catch-up too). Each layer's
//! input is then a running sum evaluated in O(1) per tap from the reference and its running sums,
//! kept in two rings. A design whose input has become constant is folded into a constant and
//! dropped. Enabling and disabling are the same operation with the identity shaper as one side.
//!
//! # Changes at rest
//! The hand-over exists to keep a move under way continuous; at rest there is nothing to hand
//! over. When the shaper is settled (one design, nothing draining or deferred) and the reference
//! has held over the longest delay of the new design too, every tap of either design reads the
//! same value, so both give exactly that value: the new design takes over outright from the next
//! sample, as if it had run all along. A switch between songs or trials is then the condition
//! asked for at once, not 0.1-1.4 s later.
//!
//! At most [`MAX_LAYERS`] designs are live at once (the current one and up to three draining). A
//! change requested while all are busy is *deferred*: it is applied as soon as the oldest design
//! has drained, and further requests meanwhile only update what will be applied. The output never
//! jumps either way.
//!
//! The running sums grow with time (about `|x| * rate` per second); their differences over one
//! hand-over lose `1e-16 * |sum| / L` rad, 3e-11 rad after a day at 1 rad and 1 kHz. [`StreamingShaper::reset`]
//! restarts them.

use libm::{cos, exp, floor, sin, sqrt};

use crate::error::ShaperError;
use crate::impulses::{check_mode, vibration_vector, Impulses, MAX_IMPULSES};

/// How an impulse between two samples is split between them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Split {
    /// In proportion to the distance to each sample.
    #[default]
    Linear,
    /// Matching the impulse's complex response at the design mode (Murphy & Watanabe); needs a
    /// designed impulse list (one with a design mode), and a mode below the Nyquist frequency.
    PoleMatched,
}

/// The default sample rate of the control loop (Hz).
pub const DEFAULT_RATE: f64 = 1000.0;

/// Most designs live at once in one shaper: the current one and up to three draining.
pub const MAX_LAYERS: usize = 4;

/// Taps of one sampled design: two per impulse at most.
const MAX_TAPS: usize = 2 * MAX_IMPULSES;

/// Buffer length (f64 slots) a design of `duration` seconds needs at `rate` Hz: rings of the
/// longest delay plus the split's second sample plus the present one, for the references (written
/// twice, so that reading a delay never wraps) and their running sums. 30 006 covers ZVDDD or
/// 3-hump EI for a 0.2 Hz mode at 1 kHz.
pub fn buffer_len(duration: f64, rate: f64) -> usize {
    let d = duration * rate;
    if d.is_finite() && d >= 0.0 && d < (usize::MAX / 4) as f64 {
        3 * (libm::ceil(d) as usize + 2)
    } else {
        usize::MAX
    }
}

/// A design sampled at the shaper's rate: weight `weight[i]` on the input `delay[i]` samples ago.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Taps {
    len: usize,
    delay: [usize; MAX_TAPS],
    weight: [f64; MAX_TAPS],
    max_delay: usize,
    /// Sum of the weights: 1 up to rounding.
    sum: f64,
    /// Group delay in samples, `sum(weight * delay)`.
    lag: f64,
}

impl Taps {
    const IDENTITY: Taps = {
        let mut weight = [0.0; MAX_TAPS];
        weight[0] = 1.0;
        Taps {
            len: 1,
            delay: [0; MAX_TAPS],
            weight,
            max_delay: 0,
            sum: 1.0,
            lag: 0.0,
        }
    };

    /// Sample `imp` at `rate` Hz, for a buffer of `ring` slots (see [`buffer_len`]).
    fn sample(imp: &Impulses, rate: f64, split: Split, ring: usize) -> Result<Taps, ShaperError> {
        let needed = buffer_len(imp.duration(), rate);
        if needed > ring {
            return Err(ShaperError::BufferTooShort { needed, len: ring });
        }
        // Pole-matched split: q = e^{p / rate}, p = sigma + i wd, the mode's pole as in V.
        let pole = match split {
            Split::Linear => None,
            Split::PoleMatched => {
                let m = imp.design_mode().ok_or(ShaperError::NoDesignMode)?;
                let wd = m.wn * sqrt(1.0 - m.zeta * m.zeta);
                if wd >= core::f64::consts::PI * rate {
                    return Err(ShaperError::AboveNyquist { wd, rate });
                }
                Some((m.zeta * m.wn / rate, wd / rate))
            }
        };
        let mut taps = Taps {
            len: 0,
            delay: [0; MAX_TAPS],
            weight: [0.0; MAX_TAPS],
            max_delay: 0,
            sum: 0.0,
            lag: 0.0,
        };
        for (&a, &t) in imp.amplitudes().iter().zip(imp.times()) {
            let x = t * rate;
            let d0 = floor(x);
            let f = x - d0;
            let (w0, w1) = match pole {
                None => (a * (1.0 - f), a * f),
                Some((s, wd)) => {
                    // a0 + a1 q = a q^f, solved for real a0, a1.
                    let (qr, qi) = (exp(s) * cos(wd), exp(s) * sin(wd));
                    let (fr, fi) = (exp(s * f) * cos(wd * f), exp(s * f) * sin(wd * f));
                    let a1 = a * fi / qi;
                    (a * fr - a1 * qr, a1)
                }
            };
            taps.push(d0 as usize, w0);
            taps.push(d0 as usize + 1, w1);
        }
        taps.normalise();
        Ok(taps)
    }

    /// Add weight `w` at `delay`, merging with the previous tap at the same delay; skips zeros.
    fn push(&mut self, delay: usize, w: f64) {
        if w == 0.0 {
            return;
        }
        if self.len > 0 && self.delay[self.len - 1] == delay {
            self.weight[self.len - 1] += w;
            return;
        }
        self.delay[self.len] = delay;
        self.weight[self.len] = w;
        self.len += 1;
        self.max_delay = self.max_delay.max(delay);
    }

    /// Scale to unit sum (the pole-matched split changes it slightly) and put the rounding into
    /// the largest weight, so that a constant input comes out exactly.
    fn normalise(&mut self) {
        let w = &mut self.weight[..self.len];
        let sum: f64 = w.iter().sum();
        w.iter_mut().for_each(|x| *x /= sum);
        let big = (0..w.len()).fold(0, |b, i| if w[i].abs() > w[b].abs() { i } else { b });
        let rest: f64 = (0..w.len()).filter(|&i| i != big).map(|i| w[i]).sum();
        w[big] = 1.0 - rest;
        self.sum = w.iter().sum();
        self.lag = (0..self.len)
            .map(|i| self.weight[i] * self.delay[i] as f64)
            .sum();
    }

    /// Hand-over length (samples) from `self` to `next`: the longer duration, and at least five
    /// times the change in group delay.
    fn blend_to(&self, next: &Taps) -> u64 {
        let lag = libm::ceil(5.0 * libm::fabs(self.lag - next.lag)) as u64;
        (self.max_delay.max(next.max_delay) as u64).max(lag).max(1)
    }
}

/// One design's share of the output. Its input is `v(p) - v_next(p)`, where `v(p)` is the sum of
/// this layer's shares `beta_m (x[m] - x[m-1])` of the increments up to sample `p`, and `v_next`
/// the next (newer) layer's.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Layer {
    taps: Taps,
    /// First sample whose increment this layer gets a share of.
    start: u64,
    /// Hand-over length (samples): the share rises `1/blend` per sample.
    blend: u64,
    /// The reference just before `start`.
    x_before: f64,
    /// The running sum of the references just before `start`.
    s_before: f64,
    /// Once the share is 1 (from sample `full()` on), `v(p) = x[p] - offset`.
    offset: f64,
}

impl Layer {
    /// The first sample from which the layer takes whole increments.
    #[inline]
    fn full(&self) -> u64 {
        self.start + self.blend - 1
    }
}

/// What a live change did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Change {
    /// Takes effect from the next sample: outright at rest, else by a hand-over (see
    /// [`StreamingShaper::draining`]).
    Applied,
    /// All [`MAX_LAYERS`] designs are busy: it takes effect when the oldest has drained.
    Deferred,
    /// Nothing to do (e.g. enabling an enabled shaper).
    Unchanged,
}

/// A streaming shaper over a buffer `B` (`[f64; N]`, `Box<[f64]>`, `Vec<f64>`, `&mut [f64]`, ...)
/// of [`buffer_len`] slots for the longest design it will run.
///
/// Build it on the heap with a boxed or `Vec` buffer: the struct itself is a few kB, so
/// `Box::new(StreamingShaper::new(vec![0.0; n], ..)?)` needs no large stack.
#[derive(Debug, Clone)]
pub struct StreamingShaper<B> {
    buf: B,
    /// Slots per ring (a third of the buffer): `[0, 2 ring)` holds the references twice over,
    /// `[2 ring, 3 ring)` their running sums.
    ring: usize,
    /// Index in each ring of the newest sample.
    head: usize,
    /// Sample number of the newest sample.
    now: u64,
    /// The newest reference.
    last: f64,
    /// The running sum of the references up to the newest, kept while a hand-over is under way
    /// (restarted at 0 by the first change after a quiet spell).
    sum: f64,
    /// The last sample of the hand-overs under way.
    blend_until: u64,
    /// From this sample on the single-design fast path applies (`u64::MAX` while designs overlap).
    steady_from: u64,
    /// Samples during which the reference has not changed.
    quiet: u64,
    rate: f64,
    split: Split,
    design: Impulses,
    design_taps: Taps,
    enabled: bool,
    layers: [Layer; MAX_LAYERS],
    count: usize,
    /// A requested change waits for a free layer.
    deferred: bool,
}

impl<B: AsRef<[f64]> + AsMut<[f64]>> StreamingShaper<B> {
    /// A shaper at `rate` Hz running `design`, enabled, at rest at 0 (call [`Self::reset`] with the
    /// present position before the first step).
    pub fn new(buf: B, rate: f64, split: Split, design: Impulses) -> Result<Self, ShaperError> {
        if !crate::limits::positive(rate) {
            return Err(ShaperError::SampleRate { value: rate });
        }
        let len = buf.as_ref().len();
        let design_taps = Taps::sample(&design, rate, split, len)?;
        let layer = Layer {
            taps: design_taps,
            start: 1,
            blend: 1,
            x_before: 0.0,
            s_before: 0.0,
            offset: 0.0,
        };
        let mut shaper = StreamingShaper {
            buf,
            ring: len / 3,
            head: 0,
            now: 0,
            last: 0.0,
            sum: 0.0,
            blend_until: 0,
            steady_from: u64::MAX,
            quiet: u64::MAX,
            rate,
            split,
            design,
            design_taps,
            enabled: true,
            layers: [layer; MAX_LAYERS],
            count: 1,
            deferred: false,
        };
        shaper.update_steady_from();
        Ok(shaper)
    }

    /// Start over at rest at `value` (the present position): drops every draining design, and the
    /// output is `value` until the reference moves.
    pub fn reset(&mut self, value: f64) {
        let value = if value.is_finite() { value } else { 0.0 };
        self.start_over(self.target(), value);
        self.last = value;
        self.quiet = u64::MAX;
    }

    /// Run `taps` alone from the next sample on, on a history that was `value` throughout: the
    /// layer reads nothing before its start (its input is 0 there), so whatever the rings hold
    /// from before does not matter, and while the reference stays `value` the output is `value`.
    fn start_over(&mut self, taps: Taps, value: f64) {
        self.sum = 0.0;
        self.blend_until = 0;
        self.layers[0] = Layer {
            taps,
            start: self.now + 1,
            blend: 1,
            x_before: value,
            s_before: 0.0,
            offset: value,
        };
        self.count = 1;
        self.deferred = false;
        self.update_steady_from();
    }

    /// Shape one sample of the reference (rad); returns the shaped command (rad).
    ///
    /// A non-finite reference is treated as a repeat of the previous one, so that one bad value
    /// cannot poison the delay line.
    #[inline]
    pub fn step(&mut self, reference: f64) -> f64 {
        let x = if reference.is_finite() {
            reference
        } else {
            self.last
        };
        let ring = self.ring;
        self.head = if self.head + 1 == ring {
            0
        } else {
            self.head + 1
        };
        self.now += 1;
        let head = self.head;
        {
            let buf = self.buf.as_mut();
            buf[head] = x;
            buf[ring + head] = x;
        }
        self.quiet = if x == self.last {
            self.quiet.saturating_add(1)
        } else {
            0
        };
        self.last = x;
        if self.now >= self.steady_from {
            self.steady(x)
        } else {
            self.changing(x)
        }
    }

    /// One design, every tap reading whole increments: `y = sum w x[n - d] + offset (1 - sum w)`.
    #[inline]
    fn steady(&self, x: f64) -> f64 {
        let first = &self.layers[0];
        let taps = &first.taps;
        if self.quiet >= taps.max_delay as u64 {
            // Settled: every tap reads the same value, which the unit-sum shaper passes exactly.
            return x;
        }
        // The mirrored ring read as one slice: `buf[end]` is the newest sample, `buf[end - d]`
        // the one d samples ago.
        let buf = &self.buf.as_ref()[self.head + 1..self.head + self.ring + 1];
        let end = self.ring - 1;
        let (w, d) = (&taps.weight[..taps.len], &taps.delay[..taps.len]);
        // Two accumulators halve the chain of dependent additions.
        let (mut a0, mut a1) = (0.0, 0.0);
        let (mut wc, mut dc) = (w.chunks_exact(2), d.chunks_exact(2));
        for (wp, dp) in (&mut wc).zip(&mut dc) {
            a0 += wp[0] * buf[end - dp[0]];
            a1 += wp[1] * buf[end - dp[1]];
        }
        for (w, d) in wc.remainder().iter().zip(dc.remainder()) {
            a0 += w * buf[end - d];
        }
        a0 + a1 + first.offset * (1.0 - taps.sum)
    }

    /// A step while designs overlap or a hand-over is under way (or just after a reset).
    fn changing(&mut self, x: f64) -> f64 {
        let now = self.now;
        if now <= self.blend_until {
            // The running sums are read only inside a hand-over.
            let prev_sum = self.sum;
            self.sum += x;
            let slot = 2 * self.ring + self.head;
            self.buf.as_mut()[slot] = self.sum;
            // A layer whose hand-over completes now: fix its offset, v(p) = x[p] - offset on.
            for layer in &mut self.layers[..self.count] {
                if layer.blend > 1 && layer.full() == now {
                    let l = layer.blend as f64;
                    let v = (l * x - layer.x_before - (prev_sum - layer.s_before)) / l;
                    layer.offset = x - v;
                }
            }
        }
        // Fold first: a design whose input is constant at this sample contributes that constant
        // whether folded or not, and once the last one is folded the fast path gives this very
        // sample exactly (so that `is_settled` holds for the output just returned).
        self.fold();
        if now >= self.steady_from {
            self.steady(x)
        } else {
            self.general()
        }
    }

    /// Recompute when the steady path applies: one layer, fully handed over, every tap past it.
    fn update_steady_from(&mut self) {
        let first = &self.layers[0];
        self.steady_from = if self.count == 1 {
            first.full() + first.taps.max_delay as u64
        } else {
            u64::MAX
        };
    }

    /// The output while designs overlap or a hand-over is under way.
    fn general(&self) -> f64 {
        let buf = self.buf.as_ref();
        let (ring, head, now) = (self.ring, self.head, self.now);
        // v of `layer` at `p = now - d`.
        let v = |layer: &Layer, d: usize| -> f64 {
            let p = match now.checked_sub(d as u64) {
                Some(p) if p >= layer.start => p,
                _ => return 0.0,
            };
            let xp = buf[head + ring - d];
            if p >= layer.full() {
                return xp - layer.offset;
            }
            // Inside the hand-over: sum of (m - start + 1) / blend * (x[m] - x[m-1]), m = start..=p.
            let s_prev = if p == layer.start {
                layer.s_before
            } else {
                // S[p - 1], d + 1 samples ago in the ring of sums.
                let back = d + 1;
                buf[2 * ring
                    + if head >= back {
                        head - back
                    } else {
                        head + ring - back
                    }]
            };
            let l = layer.blend as f64;
            (((p - layer.start + 1) as f64) * xp - layer.x_before - (s_prev - layer.s_before)) / l
        };
        let mut y = self.layers[0].offset;
        for k in 0..self.count {
            let (layer, next) = (
                &self.layers[k],
                self.layers.get(k + 1).filter(|_| k + 1 < self.count),
            );
            let taps = &layer.taps;
            for i in 0..taps.len {
                let d = taps.delay[i];
                let u = v(layer, d) - next.map_or(0.0, |n| v(n, d));
                y += taps.weight[i] * u;
            }
        }
        y
    }

    /// Drop the oldest design once its input has become constant, and apply a deferred change if
    /// there is room.
    fn fold(&mut self) {
        if self.count > 1 {
            let (old, next) = (&self.layers[0], &self.layers[1]);
            let reads_from = self.now.saturating_sub(old.taps.max_delay as u64);
            if reads_from >= old.full().max(next.full()) && self.now >= next.full() {
                // Its input is (x - old.offset) - (x - next.offset): the constant is absorbed by
                // making the next layer's offset the new base (the base is layers[0].offset).
                self.layers.copy_within(1..self.count, 0);
                self.count -= 1;
                self.update_steady_from();
                if self.deferred {
                    self.deferred = false;
                    self.change();
                }
            }
        }
    }

    /// The taps the output should be converging to.
    fn target(&self) -> Taps {
        if self.enabled {
            self.design_taps
        } else {
            Taps::IDENTITY
        }
    }

    /// Make the newest layer run `target()` from the next sample on.
    fn change(&mut self) -> Change {
        let target = self.target();
        let n = self.count;
        if self.layers[n - 1].start > self.now {
            // The newest layer has not shaped a sample yet: replace it in place.
            if n > 1 {
                let blend = self.layers[n - 2].taps.blend_to(&target);
                self.layers[n - 1].blend = blend;
                self.blend_until = self.blend_until.max(self.layers[n - 1].full());
            }
            self.layers[n - 1].taps = target;
            self.update_steady_from();
            self.deferred = false;
            return Change::Applied;
        }
        if self.layers[n - 1].taps == target {
            self.deferred = false;
            return Change::Unchanged;
        }
        if self.is_settled() && self.quiet >= target.max_delay as u64 {
            // At rest: every tap of either design reads the same reference, so each gives exactly
            // that value; the new one can take over outright, with nothing to hand over.
            self.start_over(target, self.last);
            return Change::Applied;
        }
        if n == MAX_LAYERS {
            self.deferred = true;
            return Change::Deferred;
        }
        let blend = self.layers[n - 1].taps.blend_to(&target);
        if self.now >= self.blend_until {
            self.sum = 0.0; // no hand-over under way: restart the running sums
        }
        let (x, s) = (self.last, self.sum);
        self.layers[n] = Layer {
            taps: target,
            start: self.now + 1,
            blend,
            x_before: x,
            s_before: s,
            offset: x,
        };
        self.blend_until = self.blend_until.max(self.layers[n].full());
        self.count += 1;
        self.update_steady_from();
        self.deferred = false;
        Change::Applied
    }

    /// Run `design` from the next sample on, without a jump: outright at rest, else by a hand-over
    /// (see the module doc). When disabled, the design is stored and used on enable. Fails,
    /// changing nothing, if the buffer is too short for it or the split cannot sample it.
    pub fn redesign(&mut self, design: Impulses) -> Result<Change, ShaperError> {
        let taps = Taps::sample(&design, self.rate, self.split, self.buf.as_ref().len())?;
        self.design = design;
        self.design_taps = taps;
        if self.enabled {
            Ok(self.change())
        } else {
            Ok(Change::Unchanged)
        }
    }

    /// Switch shaping on or off from the next sample on, without a jump: outright at rest, else
    /// by a hand-over (see the module doc).
    pub fn set_enabled(&mut self, enabled: bool) -> Change {
        if self.enabled == enabled {
            return Change::Unchanged;
        }
        self.enabled = enabled;
        self.change()
    }

    /// Whether shaping is on.
    pub fn is_enabled(&self) -> bool {
        self.enabled
    }

    /// The configured design (also kept while disabled).
    pub fn design(&self) -> &Impulses {
        &self.design
    }

    /// The sample rate (Hz).
    pub fn rate(&self) -> f64 {
        self.rate
    }

    /// Designs still draining after a change (0 in steady state).
    pub fn draining(&self) -> usize {
        self.count - 1
    }

    /// Whether the output equals the reference and will stay so while the reference holds: no
    /// design draining or handing over, no change deferred, the reference constant over the
    /// longest delay.
    pub fn is_settled(&self) -> bool {
        let first = &self.layers[0];
        let delay = first.taps.max_delay as u64;
        // Either every tap reads whole increments (the fast path, which returns the reference
        // itself), or the layer started without a hand-over (after a reset) and the reference
        // has not moved since: its offset is then the reference exactly. A layer that took over
        // by a hand-over has an offset from the running sums, off by rounding, so the output is
        // the reference only once the fast path applies.
        let unmoved = first.blend == 1 && self.quiet >= self.now + 1 - first.start;
        let steady = self.now >= first.full() + delay || unmoved;
        self.count == 1 && !self.deferred && self.quiet >= delay && steady
    }

    /// How much later than the reference a shaped move ends (s): the active design's duration, 0
    /// when disabled.
    pub fn delay(&self) -> f64 {
        if self.enabled {
            self.design.duration()
        } else {
            0.0
        }
    }

    /// Residual vibration `V(w, zeta)` of the design as sampled (the taps actually applied; 1 when
    /// disabled): what the sampling costs against [`Impulses::residual_vibration`].
    pub fn sampled_residual(&self, w: f64, zeta: f64) -> Result<f64, ShaperError> {
        check_mode(w, zeta)?;
        let taps = self.target();
        let dt = 1.0 / self.rate;
        let pairs = (0..taps.len).map(|i| (taps.weight[i], taps.delay[i] as f64 * dt));
        let ((c, s), _) = vibration_vector(pairs, taps.max_delay as f64 * dt, w, zeta);
        Ok(sqrt(c * c + s * s))
    }

    /// The shaped command's average lag behind the reference (s), 0 when disabled.
    pub fn group_delay(&self) -> f64 {
        if self.enabled {
            self.design.group_delay()
        } else {
            0.0
        }
    }
}

/// Shapers for several joints stepped together, e.g. the arm's 4 joints.
#[derive(Debug, Clone)]
pub struct ShaperBank<B, const J: usize> {
    joints: [StreamingShaper<B>; J],
}

impl<B: AsRef<[f64]> + AsMut<[f64]>, const J: usize> ShaperBank<B, J> {
    /// A bank of the given shapers, joint `i` in slot `i`.
    pub fn new(joints: [StreamingShaper<B>; J]) -> Self {
        ShaperBank { joints }
    }

    /// Shape one sample of every joint's reference.
    #[inline]
    pub fn step(&mut self, references: &[f64; J]) -> [f64; J] {
        let mut out = [0.0; J];
        for ((o, s), &r) in out.iter_mut().zip(&mut self.joints).zip(references) {
            *o = s.step(r);
        }
        out
    }

    /// Joint `i`'s shaper, `None` past the end.
    pub fn joint(&self, i: usize) -> Option<&StreamingShaper<B>> {
        self.joints.get(i)
    }

    /// Joint `i`'s shaper for a redesign, reset or enable/disable.
    pub fn joint_mut(&mut self, i: usize) -> Option<&mut StreamingShaper<B>> {
        self.joints.get_mut(i)
    }

    /// All shapers, joint order.
    pub fn joints_mut(&mut self) -> &mut [StreamingShaper<B>; J] {
        &mut self.joints
    }

    /// Whether every joint is settled.
    pub fn is_settled(&self) -> bool {
        self.joints.iter().all(StreamingShaper::is_settled)
    }
}
