//! Shaper designs: the closed forms and Singhose's published curve fits, by name.
//!
//! The zero-vibration family (ZV, ZVD, ZVDD, ZVDDD, MZV) and UM-ZV are exact for any damping in
//! `[0, 1)` (UM-ZV: `[0, 0.3]`); the extra-insensitive family uses the exact undamped forms at
//! `zeta = 0` and the published curve fits in `zeta` above it, only inside the range the fits were
//! made for: outside it a design is an error rather than a silently poor shaper.

use core::f64::consts::{PI, TAU};
use core::fmt;
use core::str::FromStr;

use libm::{cbrt, cos, exp, sin, sqrt};

use crate::error::{check_damping, check_frequency, ShaperError};
use crate::impulses::Impulses;

/// Default vibration tolerance of the extra-insensitive designs (5 %).
pub const DEFAULT_VTOL: f64 = 0.05;

/// The shaper families, named as in configuration files and OSC messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ShaperType {
    /// Zero vibration: 2 impulses over half a period; the shortest, least robust.
    Zv,
    /// Zero vibration and derivative: 3 impulses over one period (the paper's shaper).
    Zvd,
    /// ZV plus two derivatives: 4 impulses over 1.5 periods.
    Zvdd,
    /// ZV plus three derivatives: 5 impulses over 2 periods.
    Zvddd,
    /// Specified-insensitivity ZV of Klipper's "MZV": 3 impulses over 0.75 period.
    Mzv,
    /// Extra-insensitive: V = vtol at the design point, zeros either side; one period.
    Ei,
    /// Two-hump extra-insensitive: 4 impulses over 1.5 periods.
    TwoHumpEi,
    /// Three-hump extra-insensitive: 5 impulses over 2 periods.
    ThreeHumpEi,
    /// Unity-magnitude ZV with a negative impulse (1, -1, 1): a third of a period, overshoots.
    UmZv,
}

impl ShaperType {
    /// Every type, in the order of [`ShaperType::NAMES`].
    pub const ALL: [ShaperType; 9] = [
        ShaperType::Zv,
        ShaperType::Zvd,
        ShaperType::Zvdd,
        ShaperType::Zvddd,
        ShaperType::Mzv,
        ShaperType::Ei,
        ShaperType::TwoHumpEi,
        ShaperType::ThreeHumpEi,
        ShaperType::UmZv,
    ];

    /// The accepted names, for error messages and help texts.
    pub const NAMES: &'static str = "zv, zvd, zvdd, zvddd, mzv, ei, 2hump_ei, 3hump_ei, umzv";

    /// The name used in configuration files, OSC and the CLI.
    pub const fn name(self) -> &'static str {
        match self {
            ShaperType::Zv => "zv",
            ShaperType::Zvd => "zvd",
            ShaperType::Zvdd => "zvdd",
            ShaperType::Zvddd => "zvddd",
            ShaperType::Mzv => "mzv",
            ShaperType::Ei => "ei",
            ShaperType::TwoHumpEi => "2hump_ei",
            ShaperType::ThreeHumpEi => "3hump_ei",
            ShaperType::UmZv => "umzv",
        }
    }

    /// The damping ratios the design accepts: `(max, inclusive)`, the range being `[0, max)` or
    /// `[0, max]`.
    pub const fn damping_limit(self) -> (f64, bool) {
        match self {
            ShaperType::Zv
            | ShaperType::Zvd
            | ShaperType::Zvdd
            | ShaperType::Zvddd
            | ShaperType::Mzv => (1.0, false),
            // The fits' published range; Klipper uses the same limits.
            ShaperType::Ei | ShaperType::TwoHumpEi | ShaperType::UmZv => (0.3, true),
            ShaperType::ThreeHumpEi => (0.2, true),
        }
    }

    /// Whether the design makes V exactly zero at its design point.
    pub const fn is_zero_vibration(self) -> bool {
        !matches!(
            self,
            ShaperType::Ei | ShaperType::TwoHumpEi | ShaperType::ThreeHumpEi
        )
    }

    /// Design for the mode `wn` (rad/s), `zeta` with the default tolerance [`DEFAULT_VTOL`].
    pub fn design(self, wn: f64, zeta: f64) -> Result<Impulses, ShaperError> {
        self.design_with_tolerance(wn, zeta, DEFAULT_VTOL)
    }

    /// Design for the mode `wn` (rad/s), `zeta`, with vibration tolerance `vtol` (used by the EI
    /// family only; the others accept and ignore any valid value).
    ///
    /// `vtol` must lie in `(0, 1)`; above zero damping the EI fit is valid for `vtol <= 0.1` (its
    /// `V` at the design point is within 0.005 of `vtol` for `0.02 <= vtol <= 0.1`, within 0.008
    /// below) and the 2- and 3-hump fits exist only for 0.05.
    pub fn design_with_tolerance(
        self,
        wn: f64,
        zeta: f64,
        vtol: f64,
    ) -> Result<Impulses, ShaperError> {
        check_frequency(wn)?;
        let (max, inclusive) = self.damping_limit();
        check_damping(zeta, max, inclusive, self.name())?;
        if !(vtol > 0.0 && vtol < 1.0) {
            return Err(ShaperError::Tolerance {
                value: vtol,
                max: 1.0,
                what: "a fraction of the unshaped vibration",
            });
        }
        let root = sqrt(1.0 - zeta * zeta);
        let td = TAU / (wn * root); // damped period
        let k = exp(-zeta * PI / root);
        let design = |a: &[f64], half_periods: &[f64]| {
            let mut t = [0.0; 5];
            for (ti, h) in t.iter_mut().zip(half_periods) {
                *ti = h * td;
            }
            Impulses::designed(a, &t[..a.len()], wn, zeta)
        };
        match self {
            ShaperType::Zv => design(&[1.0, k], &[0.0, 0.5]),
            ShaperType::Zvd => design(&[1.0, 2.0 * k, k * k], &[0.0, 0.5, 1.0]),
            ShaperType::Zvdd => design(
                &[1.0, 3.0 * k, 3.0 * k * k, k * k * k],
                &[0.0, 0.5, 1.0, 1.5],
            ),
            ShaperType::Zvddd => {
                let k2 = k * k;
                design(
                    &[1.0, 4.0 * k, 6.0 * k2, 4.0 * k2 * k, k2 * k2],
                    &[0.0, 0.5, 1.0, 1.5, 2.0],
                )
            }
            ShaperType::Mzv => {
                let km = exp(-0.75 * zeta * PI / root);
                let (a, b) = (
                    1.0 - core::f64::consts::FRAC_1_SQRT_2,
                    core::f64::consts::SQRT_2 - 1.0,
                );
                design(&[a, b * km, a * km * km], &[0.0, 0.375, 0.75])
            }
            ShaperType::Ei => ei(wn, zeta, vtol, td),
            ShaperType::TwoHumpEi => hump_ei(wn, zeta, vtol, &TWO_HUMP_FIT, self),
            ShaperType::ThreeHumpEi => hump_ei(wn, zeta, vtol, &THREE_HUMP_FIT, self),
            ShaperType::UmZv => um_zv(wn, zeta),
        }
    }
}

/// EI: exact at zero damping, Singhose's fit above it.
fn ei(wn: f64, zeta: f64, vtol: f64, td: f64) -> Result<Impulses, ShaperError> {
    if zeta == 0.0 {
        let (a, b) = ((1.0 + vtol) / 4.0, (1.0 - vtol) / 2.0);
        return Impulses::designed(&[a, b, a], &[0.0, 0.5 * td, td], wn, zeta);
    }
    if vtol > 0.1 {
        return Err(ShaperError::Tolerance {
            value: vtol,
            max: 0.1,
            what: "the damped EI curve fit's range",
        });
    }
    let (v, z) = (vtol, zeta);
    let a1 = (0.24968 + 0.24961 * v) + ((0.80008 + 1.23328 * v) + (0.49599 + 3.17316 * v) * z) * z;
    let a3 = (0.25149 + 0.21474 * v) + ((-0.83249 + 1.41498 * v) + (0.85181 - 4.90094 * v) * z) * z;
    let t2 = 0.4999
        + (((0.46159 + 8.57843 * v) * v)
            + (((4.26169 - 108.644 * v) * v) + ((1.75601 + 336.989 * v) * v) * z) * z)
            * z;
    Impulses::designed(&[a1, 1.0 - a1 - a3, a3], &[0.0, t2 * td, td], wn, zeta)
}

/// A multi-hump EI curve fit: per impulse, cubic polynomials in zeta of the time (in undamped
/// periods) and of the amplitude, for vtol = 0.05 (Singhose, as tabulated in Klipper).
struct HumpFit<const N: usize> {
    time: [[f64; 4]; N],
    amp: [[f64; 4]; N],
}

const TWO_HUMP_FIT: HumpFit<4> = HumpFit {
    time: [
        [0.0, 0.0, 0.0, 0.0],
        [0.49890, 0.16270, -0.54262, 6.16180],
        [0.99748, 0.18382, -1.58270, 8.17120],
        [1.49920, -0.09297, -0.28338, 1.85710],
    ],
    amp: [
        [0.16054, 0.76699, 2.26560, -1.22750],
        [0.33911, 0.45081, -2.58080, 1.73650],
        [0.34089, -0.61533, -0.68765, 0.42261],
        [0.15997, -0.60246, 1.00280, -0.93145],
    ],
};

const THREE_HUMP_FIT: HumpFit<5> = HumpFit {
    time: [
        [0.0, 0.0, 0.0, 0.0],
        [0.49974, 0.23834, 0.44559, 12.4720],
        [0.99849, 0.29808, -2.36460, 23.3990],
        [1.49870, 0.10306, -2.01390, 17.0320],
        [1.99960, -0.28231, 0.61536, 5.40450],
    ],
    amp: [
        [0.11275, 0.76632, 3.29160, -1.44380],
        [0.23698, 0.61164, -2.57850, 4.85220],
        [0.30008, -0.19062, -2.14560, 0.13744],
        [0.23775, -0.73297, 0.46885, -2.08650],
        [0.11244, -0.45439, 0.96382, -1.46000],
    ],
};

/// `c0 + c1 z + c2 z^2 + c3 z^3`.
fn cubic(c: &[f64; 4], z: f64) -> f64 {
    ((c[3] * z + c[2]) * z + c[1]) * z + c[0]
}

fn hump_ei<const N: usize>(
    wn: f64,
    zeta: f64,
    vtol: f64,
    fit: &HumpFit<N>,
    kind: ShaperType,
) -> Result<Impulses, ShaperError> {
    let t0 = TAU / wn; // undamped period: the fits' time unit
    let mut a = [0.0; N];
    let mut t = [0.0; N];
    if zeta == 0.0 {
        // The exact undamped designs (Singhose, Seering & Singer), valid for any tolerance.
        let halves = [0.0, 0.5, 1.0, 1.5, 2.0];
        for (ti, h) in t.iter_mut().zip(halves) {
            *ti = h * t0;
        }
        if N == 4 {
            let x = cbrt(vtol * vtol * (sqrt(1.0 - vtol * vtol) + 1.0));
            let a1 = (3.0 * x * x + 2.0 * x + 3.0 * vtol * vtol) / (16.0 * x);
            a.copy_from_slice(&[a1, 0.5 - a1, 0.5 - a1, a1][..N]);
        } else {
            let a1 = (1.0 + 3.0 * vtol + 2.0 * sqrt(2.0 * vtol * (vtol + 1.0))) / 16.0;
            let a2 = (1.0 - vtol) / 4.0;
            a.copy_from_slice(&[a1, a2, 1.0 - 2.0 * (a1 + a2), a2, a1][..N]);
        }
        return Impulses::designed(&a, &t, wn, zeta);
    }
    if vtol != DEFAULT_VTOL {
        return Err(ShaperError::Tolerance {
            value: vtol,
            max: DEFAULT_VTOL,
            what: match kind {
                ShaperType::TwoHumpEi => {
                    "the damped 2-hump EI curve fit exists only for vtol = 0.05"
                }
                _ => "the damped 3-hump EI curve fit exists only for vtol = 0.05",
            },
        });
    }
    for i in 0..N {
        t[i] = cubic(&fit.time[i], zeta) * t0;
        a[i] = cubic(&fit.amp[i], zeta);
    }
    Impulses::designed(&a, &t, wn, zeta)
}

/// UM-ZV: amplitudes (1, -1, 1); the two times solved by Newton's method from the undamped
/// solution (T/6, T/3) so that the vibration vector vanishes exactly.
fn um_zv(wn: f64, zeta: f64) -> Result<Impulses, ShaperError> {
    let root = sqrt(1.0 - zeta * zeta);
    let beta = zeta / root; // magnitude growth per radian of phase
                            // Unknown phases p2 = wd t2, p3 = wd t3; residual f = 1 - e^{b p2} e^{i p2} + e^{b p3} e^{i p3}.
    let (mut p2, mut p3) = (PI / 3.0, 2.0 * PI / 3.0);
    let mut converged = false;
    for _ in 0..50 {
        let (e2, e3) = (exp(beta * p2), exp(beta * p3));
        let (c2, s2, c3, s3) = (cos(p2), sin(p2), cos(p3), sin(p3));
        let fr = 1.0 - e2 * c2 + e3 * c3;
        let fi = -e2 * s2 + e3 * s3;
        if fr.abs() < 1e-15 && fi.abs() < 1e-15 {
            converged = true;
            break;
        }
        // Jacobian of (fr, fi) in (p2, p3).
        let j11 = -e2 * (beta * c2 - s2);
        let j21 = -e2 * (beta * s2 + c2);
        let j12 = e3 * (beta * c3 - s3);
        let j22 = e3 * (beta * s3 + c3);
        let det = j11 * j22 - j12 * j21;
        if det.abs() <= 1e-300 || det.is_nan() {
            break;
        }
        p2 -= (j22 * fr - j12 * fi) / det;
        p3 -= (-j21 * fr + j11 * fi) / det;
    }
    if !(converged && 0.0 < p2 && p2 < p3 && p3 < PI) {
        return Err(ShaperError::NoConvergence { what: "UM-ZV" });
    }
    let wd = wn * root;
    Impulses::designed(&[1.0, -1.0, 1.0], &[0.0, p2 / wd, p3 / wd], wn, zeta)
}

impl fmt::Display for ShaperType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ShaperType {
    type Err = ShaperError;

    /// Parse one of [`ShaperType::NAMES`] (ASCII case-insensitive, surrounding spaces ignored).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim();
        ShaperType::ALL
            .into_iter()
            .find(|k| k.name().eq_ignore_ascii_case(t))
            .ok_or(ShaperError::UnknownType(UnknownName::new(t)))
    }
}

/// A rejected shaper name, kept inline (no allocation) and cut to 32 bytes, for the error message.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct UnknownName {
    buf: [u8; 32],
    len: usize,
}

impl UnknownName {
    fn new(s: &str) -> Self {
        let mut len = s.len().min(32);
        while !s.is_char_boundary(len) {
            len -= 1;
        }
        let mut buf = [0; 32];
        buf[..len].copy_from_slice(&s.as_bytes()[..len]);
        UnknownName { buf, len }
    }

    /// The (possibly shortened) name as given.
    pub fn as_str(&self) -> &str {
        core::str::from_utf8(&self.buf[..self.len]).unwrap_or("")
    }
}

impl fmt::Display for UnknownName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl fmt::Debug for UnknownName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}
