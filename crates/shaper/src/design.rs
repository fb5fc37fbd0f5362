//! Shaper designs: the closed forms and Singhose's published curve fits, one table row per type.
//!
//! Everything the rest of the project knows about a shaper type is in its row of the table below
//! (the layout follows Klipper's `shaper_defs.py`: one row per shaper, the design function in it):
//! its name, the damping its design accepts, its [`Family`] (whether it takes a vibration
//! tolerance), whether it has a negative impulse, and the design itself. Names, parsing, the list
//! of valid names in messages, the limits and `ident`'s recommendation candidates are read from
//! it, so adding a type is adding a row.
//!
//! The zero-vibration designs are exact for any damping their row accepts; the extra-insensitive
//! ones use the exact undamped forms at `zeta = 0` and the published curve fits in `zeta` above it,
//! only inside the range the fits were made for: outside it a design is an error rather than a
//! silently poor shaper.

use core::f64::consts::{PI, TAU};
use core::fmt;
use core::str::FromStr;

use libm::{cbrt, cos, exp, sin, sqrt};

use crate::error::{ShaperError, UnknownName};
use crate::impulses::Impulses;
use crate::limits::{check_damping, check_frequency, DampingRange};

/// Default vibration tolerance of the extra-insensitive designs (5 %).
pub const DEFAULT_VTOL: f64 = 0.05;

/// What a design promises at its design point, which decides whether it takes a tolerance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Family {
    /// `V = 0` at the design point by construction; a vibration tolerance has no meaning for it.
    ZeroVibration,
    /// Built to hold `V` under a tolerance `vtol` over a band as wide as possible: it takes `vtol`.
    ExtraInsensitive,
}

impl Family {
    /// The names of this family's types, for messages such as "vtol applies only to ...".
    pub const fn names(self) -> Names {
        Names { only: Some(self) }
    }
}

/// One shaper type's facts: its row in the table.
struct Row {
    /// The name in configuration files, OSC and the CLI.
    name: &'static str,
    family: Family,
    /// The damping ratios the design covers.
    damping: DampingRange,
    /// Whether an impulse is negative: such a shaper overshoots a ramp (and the arm's goal).
    negative_impulse: bool,
    /// The design, for a validated design point.
    design: fn(&Point) -> Result<Impulses, ShaperError>,
}

/// Defines [`ShaperType`] and the table together from one list of rows, so that the variants and
/// the rows cannot drift apart: variant `i` is row `i`.
macro_rules! shaper_types {
    ($($(#[$doc:meta])* $variant:ident => $row:expr,)*) => {
        /// The shaper types, named as in configuration files and OSC messages.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum ShaperType {
            $($(#[$doc])* $variant,)*
        }

        impl ShaperType {
            /// Every type, in table order.
            pub const ALL: [ShaperType; ROWS.len()] = [$(ShaperType::$variant,)*];
        }

        /// The table: row `i` describes the variant of discriminant `i`.
        const ROWS: [Row; [$(stringify!($variant),)*].len()] = [$($row,)*];
    };
}

shaper_types! {
    /// Zero vibration: 2 impulses over half a period; the shortest, least robust.
    Zv => Row {
        name: "zv",
        family: Family::ZeroVibration,
        damping: DampingRange::UNDERDAMPED,
        negative_impulse: false,
        design: zv,
    },
    /// Zero vibration and derivative: 3 impulses over one period (the seed paper's shaper:
    /// docs/reference.md, *Mount model*).
    Zvd => Row {
        name: "zvd",
        family: Family::ZeroVibration,
        damping: DampingRange::UNDERDAMPED,
        negative_impulse: false,
        design: zvd,
    },
    /// ZV plus two derivatives: 4 impulses over 1.5 periods.
    Zvdd => Row {
        name: "zvdd",
        family: Family::ZeroVibration,
        damping: DampingRange::UNDERDAMPED,
        negative_impulse: false,
        design: zvdd,
    },
    /// ZV plus three derivatives: 5 impulses over 2 periods.
    Zvddd => Row {
        name: "zvddd",
        family: Family::ZeroVibration,
        damping: DampingRange::UNDERDAMPED,
        negative_impulse: false,
        design: zvddd,
    },
    /// Specified-insensitivity ZV of Klipper's "MZV": 3 impulses over 0.75 period.
    Mzv => Row {
        name: "mzv",
        family: Family::ZeroVibration,
        damping: DampingRange::UNDERDAMPED,
        negative_impulse: false,
        design: mzv,
    },
    /// Extra-insensitive: V = vtol at the design point, zeros either side; one period.
    // The EI rows' damping ranges are the fits' published ones; Klipper uses the same limits.
    Ei => Row {
        name: "ei",
        family: Family::ExtraInsensitive,
        damping: DampingRange::up_to(0.3),
        negative_impulse: false,
        design: ei,
    },
    /// Two-hump extra-insensitive: 4 impulses over 1.5 periods.
    TwoHumpEi => Row {
        name: "2hump_ei",
        family: Family::ExtraInsensitive,
        damping: DampingRange::up_to(0.3),
        negative_impulse: false,
        design: two_hump_ei,
    },
    /// Three-hump extra-insensitive: 5 impulses over 2 periods.
    ThreeHumpEi => Row {
        name: "3hump_ei",
        family: Family::ExtraInsensitive,
        damping: DampingRange::up_to(0.2),
        negative_impulse: false,
        design: three_hump_ei,
    },
    /// Unity-magnitude ZV with a negative impulse (1, -1, 1): a third of a period, overshoots.
    // Exact; the damping range is the one its Newton solution (from the undamped times) is
    // checked over (docs/reference.md, *Shaper designs*).
    UmZv => Row {
        name: "umzv",
        family: Family::ZeroVibration,
        damping: DampingRange::up_to(0.3),
        negative_impulse: true,
        design: um_zv,
    },
}

impl ShaperType {
    /// The accepted names, comma-separated, for error messages and help texts.
    pub const NAMES: Names = Names { only: None };

    /// Every type's name, in table order: what the message about a refused name lists.
    const NAME_LIST: [&'static str; ROWS.len()] = {
        let mut names = [""; ROWS.len()];
        let mut i = 0;
        while i < ROWS.len() {
            names[i] = ROWS[i].name;
            i += 1;
        }
        names
    };

    const fn row(self) -> &'static Row {
        &ROWS[self as usize]
    }

    /// The name used in configuration files, OSC and the CLI.
    pub const fn name(self) -> &'static str {
        self.row().name
    }

    /// The damping ratios the design accepts.
    pub const fn damping(self) -> DampingRange {
        self.row().damping
    }

    /// The design's family.
    pub const fn family(self) -> Family {
        self.row().family
    }

    /// Whether the design takes a vibration tolerance (`vtol`): the extra-insensitive family.
    pub const fn uses_vtol(self) -> bool {
        matches!(self.family(), Family::ExtraInsensitive)
    }

    /// Whether the design has a negative impulse, so that a shaped ramp overshoots its goal.
    pub const fn has_negative_impulse(self) -> bool {
        self.row().negative_impulse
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
        let row = self.row();
        check_frequency(wn)?;
        check_damping(zeta, row.damping, row.name)?;
        if !(vtol > 0.0 && vtol < 1.0) {
            return Err(ShaperError::Tolerance {
                value: vtol,
                max: 1.0,
                what: "a fraction of the unshaped vibration",
            });
        }
        let root = sqrt(1.0 - zeta * zeta);
        (row.design)(&Point {
            wn,
            zeta,
            vtol,
            root,
            td: TAU / (wn * root),
            k: exp(-zeta * PI / root),
        })
    }
}

/// A validated design point and the quantities most designs are written in.
struct Point {
    /// Natural frequency (rad/s).
    wn: f64,
    /// Damping ratio, within the row's range.
    zeta: f64,
    /// Vibration tolerance, in `(0, 1)`.
    vtol: f64,
    /// `sqrt(1 - zeta^2)`.
    root: f64,
    /// Damped period (s).
    td: f64,
    /// Decay of the mode over half a damped period, `exp(-zeta pi / root)`.
    k: f64,
}

impl Point {
    /// Amplitudes `a` at `periods` damped periods (up to 5 impulses).
    fn at_periods(&self, a: &[f64], periods: &[f64]) -> Result<Impulses, ShaperError> {
        let mut t = [0.0; 5];
        for (ti, h) in t.iter_mut().zip(periods) {
            *ti = h * self.td;
        }
        Impulses::designed(a, &t[..a.len()], self.wn, self.zeta)
    }
}

fn zv(p: &Point) -> Result<Impulses, ShaperError> {
    p.at_periods(&[1.0, p.k], &[0.0, 0.5])
}

fn zvd(p: &Point) -> Result<Impulses, ShaperError> {
    let k = p.k;
    p.at_periods(&[1.0, 2.0 * k, k * k], &[0.0, 0.5, 1.0])
}

fn zvdd(p: &Point) -> Result<Impulses, ShaperError> {
    let k = p.k;
    p.at_periods(
        &[1.0, 3.0 * k, 3.0 * k * k, k * k * k],
        &[0.0, 0.5, 1.0, 1.5],
    )
}

fn zvddd(p: &Point) -> Result<Impulses, ShaperError> {
    let (k, k2) = (p.k, p.k * p.k);
    p.at_periods(
        &[1.0, 4.0 * k, 6.0 * k2, 4.0 * k2 * k, k2 * k2],
        &[0.0, 0.5, 1.0, 1.5, 2.0],
    )
}

fn mzv(p: &Point) -> Result<Impulses, ShaperError> {
    let km = exp(-0.75 * p.zeta * PI / p.root);
    let (a, b) = (
        1.0 - core::f64::consts::FRAC_1_SQRT_2,
        core::f64::consts::SQRT_2 - 1.0,
    );
    p.at_periods(&[a, b * km, a * km * km], &[0.0, 0.375, 0.75])
}

/// EI: exact at zero damping, Singhose's fit above it.
fn ei(p: &Point) -> Result<Impulses, ShaperError> {
    let (wn, zeta, vtol, td) = (p.wn, p.zeta, p.vtol, p.td);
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

fn two_hump_ei(p: &Point) -> Result<Impulses, ShaperError> {
    hump_ei(p, &TWO_HUMP_FIT)
}

fn three_hump_ei(p: &Point) -> Result<Impulses, ShaperError> {
    hump_ei(p, &THREE_HUMP_FIT)
}

/// A multi-hump EI curve fit: per impulse, cubic polynomials in zeta of the time (in undamped
/// periods) and of the amplitude, for vtol = 0.05 (Singhose, as tabulated in Klipper).
struct HumpFit<const N: usize> {
    time: [[f64; 4]; N],
    amp: [[f64; 4]; N],
    /// Why a damped design with another tolerance is refused.
    only_default_vtol: &'static str,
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
    only_default_vtol: "the damped 2-hump EI curve fit exists only for vtol = 0.05",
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
    only_default_vtol: "the damped 3-hump EI curve fit exists only for vtol = 0.05",
};

/// `c0 + c1 z + c2 z^2 + c3 z^3`.
fn cubic(c: &[f64; 4], z: f64) -> f64 {
    ((c[3] * z + c[2]) * z + c[1]) * z + c[0]
}

fn hump_ei<const N: usize>(p: &Point, fit: &HumpFit<N>) -> Result<Impulses, ShaperError> {
    let (wn, zeta, vtol) = (p.wn, p.zeta, p.vtol);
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
            what: fit.only_default_vtol,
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
fn um_zv(p: &Point) -> Result<Impulses, ShaperError> {
    let (wn, zeta, root) = (p.wn, p.zeta, p.root);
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
            .ok_or(ShaperError::UnknownType(UnknownName::new(
                t,
                &ShaperType::NAME_LIST,
            )))
    }
}

/// The names of a set of shaper types, displayed comma-separated in table order: the list in
/// messages and help texts, read from the table so that it cannot miss a type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Names {
    /// `None`: every type.
    only: Option<Family>,
}

impl fmt::Display for Names {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let chosen = ShaperType::ALL
            .into_iter()
            .filter(|k| self.only.is_none_or(|family| k.family() == family));
        for (i, kind) in chosen.enumerate() {
            if i > 0 {
                f.write_str(", ")?;
            }
            f.write_str(kind.name())?;
        }
        Ok(())
    }
}
