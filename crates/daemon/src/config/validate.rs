//! From the file as written ([`super::raw`]), with any [`Override`]s set in it, to a [`Config`]:
//! defaults, range checks, cross references, and the bus-time budget. Every error carries the span
//! of the value it is about (in the text or of an override), or of its table when the value was
//! left to its default.

mod joints;
mod notes;
mod sim;

use std::net::SocketAddr;
use std::ops::Range;
use std::path::PathBuf;

use serde::Deserialize as _;
use toml::de::DeTable;

use super::overrides::{Override, Overrides};
use super::raw::{RawConfig, RawDrift, RawJoint, RawNote, RawShaper, S};
use super::shaping::{design, ParamError};
use super::{
    BusConfig, BusPort, Config, ConfigError, Decimation, DriftConfig, FastSyncRead, FoxgloveConfig,
    IpRange, Joint, JointIndex, LogConfig, LoopConfig, MidiNote, Note, OscConfig, SafetyConfig,
    Settings, ShaperConfig, ShaperSchedule, SimArmLinks, SimConfig, Strike, MAX_JOINTS,
    SERVO_BAUDS,
};
use shaper::{Family, ShaperType, DEFAULT_VTOL};

/// Fastest a joint may be asked to ramp: the MX-64(2.0)'s velocity limit, 435 x 0.229 rpm (rad/s).
const MAX_JOINT_VELOCITY: f64 = 10.4;
/// Longest tracking lag a joint may declare (ms): a servo that follows its command later than this
/// is mistuned, not slow, and a note would have to start a fifth of a second early.
const MAX_LAG_MS: f64 = 200.0;

type Result<T> = std::result::Result<T, ConfigError>;

/// Parse, set the overrides, validate.
pub(super) fn parse<'a>(
    text: &'a str,
    origin: &'a str,
    overrides: &'a [Override],
) -> Result<Config> {
    let ctx = Ctx {
        text,
        origin,
        overrides: Overrides::new(overrides, text.len()),
    };
    let toml_err = |e: toml::de::Error| {
        let span = e.span().unwrap_or(0..0);
        ctx.err(span, e.message().trim_end().to_owned())
    };
    let mut doc = DeTable::parse(text).map_err(toml_err)?;
    ctx.overrides
        .apply(doc.get_mut())
        .map_err(|(span, message)| ctx.err(span, message))?;
    let raw = RawConfig::deserialize(toml::de::Deserializer::from(doc)).map_err(toml_err)?;
    ctx.config(raw)
}

/// What is being validated, for turning spans into positions or flags.
struct Ctx<'a> {
    text: &'a str,
    origin: &'a str,
    overrides: Overrides<'a>,
}

/// An optional spanned value with its default and the span to blame when the default is used.
fn or_default<T: Clone>(v: &Option<S<T>>, default: T, table: &Range<usize>) -> (T, Range<usize>) {
    match v {
        Some(s) => (s.get_ref().clone(), s.span()),
        None => (default, table.clone()),
    }
}

impl Ctx<'_> {
    fn err(&self, span: Range<usize>, message: impl Into<String>) -> ConfigError {
        match self.overrides.at(&span) {
            Some(o) => ConfigError::unplaced(o.source(), message),
            None => ConfigError::at(self.origin, self.text, span, message),
        }
    }

    /// An integer in `range`, converted.
    fn int<T: TryFrom<i64>>(
        &self,
        key: &str,
        (v, span): (i64, Range<usize>),
        range: std::ops::RangeInclusive<i64>,
        unit: &str,
    ) -> Result<T> {
        if !range.contains(&v) {
            return Err(self.err(
                span,
                format!(
                    "{key} = {v}{unit} is out of range: allowed {}..={}{unit}",
                    range.start(),
                    range.end()
                ),
            ));
        }
        T::try_from(v).map_err(|_| self.err(span, format!("{key} = {v} does not fit")))
    }

    /// A finite number in `[lo, hi]`.
    fn num(
        &self,
        key: &str,
        (v, span): (f64, Range<usize>),
        lo: f64,
        hi: f64,
        unit: &str,
    ) -> Result<f64> {
        if !v.is_finite() || v < lo || v > hi {
            return Err(self.err(
                span,
                format!("{key} = {v}{unit} is out of range: allowed [{lo}, {hi}]{unit}"),
            ));
        }
        Ok(v)
    }

    fn config(&self, raw: RawConfig) -> Result<Config> {
        let bus = self.bus(&raw)?;
        let control_loop = self.control_loop(&raw)?;
        let osc = self.osc(&raw, &control_loop)?;
        let foxglove = self.foxglove(&raw)?;
        let log = self.log(&raw)?;
        let joints = self.joints(&raw.joint, &control_loop)?;
        let notes = self.notes(&raw.note, &joints)?;
        let sim = self.sim(&raw, &joints)?;
        let safety = self.safety(&raw, &control_loop)?;
        let cfg = Settings {
            bus,
            control_loop,
            osc,
            foxglove,
            log,
            joints,
            notes,
            sim,
            safety,
        };
        self.budget(&raw, &cfg)?;
        Ok(Config(cfg))
    }

    fn bus(&self, raw: &RawConfig) -> Result<BusConfig> {
        let Some(bus) = &raw.bus else {
            return Err(self.err(
                0..0,
                "missing [bus] table: add [bus] with port = \"/dev/ttyUSB0\" (or \"sim\")",
            ));
        };
        let t = bus.span();
        let b = bus.get_ref();
        let port = match b.port.get_ref().as_str() {
            "" => {
                return Err(self.err(
                    b.port.span(),
                    "bus.port is empty: give a serial device such as /dev/ttyUSB0, or \"sim\"",
                ))
            }
            "sim" => BusPort::Sim,
            p => BusPort::Device(PathBuf::from(p)),
        };
        let (baud, baud_span) = or_default(&b.baud, 1_000_000, &t);
        let baud = u32::try_from(baud).ok().filter(|b| SERVO_BAUDS.contains(b)).ok_or_else(|| {
            self.err(baud_span, format!("bus.baud = {baud} is not a baud rate of the MX-64(2.0): use one of {SERVO_BAUDS:?}"))
        })?;
        let (rd, rd_span) = or_default(&b.return_delay_us, 500, &t);
        let return_delay_us: u32 =
            self.int("bus.return_delay_us", (rd, rd_span.clone()), 0..=508, " us")?;
        if !return_delay_us.is_multiple_of(2) {
            return Err(self.err(
                rd_span,
                format!(
                    "bus.return_delay_us = {rd} us is not a multiple of 2 us, the servos' unit"
                ),
            ));
        }
        let usb_allowance_us = self.int(
            "bus.usb_allowance_us",
            or_default(&b.usb_allowance_us, 1000, &t),
            0..=20_000,
            " us",
        )?;
        let (fast, fast_span) = or_default(&b.fast_sync_read, "auto".to_owned(), &t);
        let fast_sync_read = FastSyncRead::VALUES
            .iter()
            .find(|(name, _)| *name == fast)
            .map(|&(_, v)| v)
            .ok_or_else(|| {
                self.err(
                    fast_span,
                    format!("bus.fast_sync_read = {fast:?} is not \"auto\" or \"off\""),
                )
            })?;
        Ok(BusConfig {
            port,
            baud,
            return_delay_us,
            usb_allowance_us,
            fast_sync_read,
        })
    }

    fn control_loop(&self, raw: &RawConfig) -> Result<LoopConfig> {
        let t = raw.control_loop.as_ref().map_or(0..0, |l| l.span());
        let (rate, state, gap) = raw.control_loop.as_ref().map_or((None, None, None), |l| {
            let l = l.get_ref();
            (l.rate_hz.clone(), l.state_hz.clone(), l.max_gap_ms.clone())
        });
        let rate_hz: u32 = self.int(
            "loop.rate_hz",
            or_default(&rate, 1000, &t),
            50..=2000,
            " Hz",
        )?;
        let (s, s_span) = or_default(&state, 200, &t);
        let state_hz: u32 = self.int(
            "loop.state_hz",
            (s, s_span.clone()),
            1..=i64::from(rate_hz),
            " Hz",
        )?;
        if !rate_hz.is_multiple_of(state_hz) {
            let near: Vec<String> = (1..=rate_hz)
                .filter(|d| rate_hz.is_multiple_of(*d))
                .filter(|d| d.abs_diff(state_hz) * 2 <= state_hz)
                .map(|d| d.to_string())
                .collect();
            return Err(self.err(
                s_span,
                format!(
                    "loop.state_hz = {state_hz} Hz does not divide loop.rate_hz = {rate_hz} Hz: state reads \
                     happen every whole number of ticks; use a divisor such as {}",
                    near.join(", ")
                ),
            ));
        }
        let max_gap_ms = self.int(
            "loop.max_gap_ms",
            or_default(&gap, 250, &t),
            10..=1000,
            " ms",
        )?;
        Ok(LoopConfig {
            rate_hz,
            state_hz,
            max_gap_ms,
        })
    }

    fn addr(&self, key: &str, (v, span): (String, Range<usize>)) -> Result<SocketAddr> {
        v.parse().map_err(|_| {
            self.err(
                span,
                format!("{key} = \"{v}\" is not an ip:port address such as \"127.0.0.1:7400\""),
            )
        })
    }

    fn osc(&self, raw: &RawConfig, lp: &LoopConfig) -> Result<OscConfig> {
        let t = raw.osc.as_ref().map_or(0..0, |o| o.span());
        let o = raw.osc.as_ref().map(|o| o.get_ref());
        let (listen, listen_span) = or_default(
            &o.and_then(|o| o.listen.clone()),
            "127.0.0.1:7400".into(),
            &t,
        );
        let listen = self.addr("osc.listen", (listen, listen_span.clone()))?;
        let (reply, reply_span) = or_default(
            &o.and_then(|o| o.reply.clone()),
            "127.0.0.1:7401".into(),
            &t,
        );
        let reply = self.addr("osc.reply", (reply, reply_span.clone()))?;
        if reply == listen {
            // Blame the reply address, unless only the listen address was overridden: then the
            // override is what made them equal.
            let listen_only = self.overrides.at(&listen_span).is_some()
                && self.overrides.at(&reply_span).is_none();
            return Err(if listen_only {
                self.err(listen_span, format!("osc.listen = {listen} is the reply address (osc.reply): replies would come back as input; use another port"))
            } else {
                self.err(reply_span, format!("osc.reply = {reply} is the listen address: replies would come back as input; use another port"))
            });
        }
        let allow = self.allow(
            "osc",
            o.and_then(|o| o.allow.as_ref()),
            (listen, listen_span),
            ("OSC", "move the arm", "send"),
        )?;
        if !allow.iter().any(|r| r.contains(reply.ip())) {
            return Err(self.err(
                reply_span,
                format!("osc.reply = {reply} is outside osc.allow: telemetry would go to a host that may not send; add {} to osc.allow or reply to an allowed host", reply.ip()),
            ));
        }
        let telemetry_hz = self.int(
            "osc.telemetry_hz",
            or_default(&o.and_then(|o| o.telemetry_hz.clone()), 50, &t),
            0..=i64::from(lp.rate_hz.min(1000)),
            " Hz",
        )?;
        let max_ahead_s = self.num(
            "osc.max_ahead_s",
            or_default(&o.and_then(|o| o.max_ahead_s.clone()), 60.0, &t),
            0.001,
            3600.0,
            " s",
        )?;
        Ok(OscConfig {
            listen,
            reply,
            allow,
            telemetry_hz,
            max_ahead_s,
        })
    }

    /// `{section}.allow`, or this host only when it is not given; a listen address other hosts
    /// can reach (`0.0.0.0` included) needs it. `takes` says what the listen address takes from
    /// the network, `risk` what a host of it could then do and `verb` what an allowed host does,
    /// for the messages.
    fn allow(
        &self,
        section: &str,
        allow: Option<&S<Vec<S<String>>>>,
        (listen, listen_span): (SocketAddr, Range<usize>),
        (takes, risk, verb): (&str, &str, &str),
    ) -> Result<Vec<IpRange>> {
        let Some(allow) = allow else {
            if !listen.ip().is_loopback() {
                return Err(self.err(
                    listen_span,
                    format!("{section}.listen = {listen} takes {takes} from the network, where any host could {risk}: list the hosts that may {verb} in {section}.allow (e.g. allow = [\"192.168.1.20\", \"10.0.0.0/24\"]), or listen on 127.0.0.1"),
                ));
            }
            return Ok(IpRange::LOOPBACK.to_vec());
        };
        if allow.get_ref().is_empty() {
            return Err(self.err(
                allow.span(),
                format!("{section}.allow = [] lets no host {verb}: list addresses or ranges, or leave it out for this host only"),
            ));
        }
        allow
            .get_ref()
            .iter()
            .map(|entry| {
                entry.get_ref().parse::<IpRange>().map_err(|why| {
                    self.err(
                        entry.span(),
                        format!("{section}.allow: {why}; give an address (\"192.168.1.20\") or a CIDR range (\"10.0.0.0/24\")"),
                    )
                })
            })
            .collect()
    }

    fn foxglove(&self, raw: &RawConfig) -> Result<FoxgloveConfig> {
        let t = raw.foxglove.as_ref().map_or(0..0, |f| f.span());
        let f = raw.foxglove.as_ref().map(|f| f.get_ref());
        let listen = match f.and_then(|f| f.listen.as_ref()) {
            Some(l) => Some((
                self.addr("foxglove.listen", (l.get_ref().clone(), l.span()))?,
                l.span(),
            )),
            None => None,
        };
        let allow = match &listen {
            Some((addr, span)) => self.allow(
                "foxglove",
                f.and_then(|f| f.allow.as_ref()),
                (*addr, span.clone()),
                ("viewers", "watch the arm and the wearer", "watch"),
            )?,
            None => IpRange::LOOPBACK.to_vec(),
        };
        let d = f.and_then(|f| f.decimate.as_ref());
        let dt = d.map_or(t.clone(), |d| d.span());
        let d = d.map(|d| d.get_ref());
        let every = |key: &str, v: Option<&S<i64>>, default: i64| -> Result<u32> {
            self.int(
                &format!("foxglove.decimate.{key}"),
                or_default(&v.cloned(), default, &dt),
                1..=1000,
                "",
            )
        };
        let decimate = Decimation {
            command: every("command", d.and_then(|d| d.command.as_ref()), 20)?,
            state: every("state", d.and_then(|d| d.state.as_ref()), 4)?,
            link: every("link", d.and_then(|d| d.link.as_ref()), 10)?,
        };
        Ok(FoxgloveConfig {
            listen: listen.map(|(a, _)| a),
            allow,
            decimate,
        })
    }

    fn log(&self, raw: &RawConfig) -> Result<LogConfig> {
        let t = raw.log.as_ref().map_or(0..0, |l| l.span());
        let l = raw.log.as_ref().map(|l| l.get_ref());
        let (dir, dir_span) = or_default(&l.and_then(|l| l.dir.clone()), "logs".into(), &t);
        if dir.is_empty() {
            return Err(self.err(
                dir_span,
                "log.dir is empty: give a directory for the MCAP files",
            ));
        }
        let flush_ms = self.int(
            "log.flush_ms",
            or_default(&l.and_then(|l| l.flush_ms.clone()), 500, &t),
            10..=10_000,
            " ms",
        )?;
        let rotate_mb = self.int(
            "log.rotate_mb",
            or_default(&l.and_then(|l| l.rotate_mb.clone()), 1024, &t),
            1..=1_048_576,
            " MB",
        )?;
        Ok(LogConfig {
            dir: PathBuf::from(dir),
            flush_ms,
            rotate_mb,
        })
    }

    fn safety(&self, raw: &RawConfig, lp: &LoopConfig) -> Result<SafetyConfig> {
        let t = raw.safety.as_ref().map_or(0..0, |s| s.span());
        let s = raw.safety.as_ref().map(|s| s.get_ref());
        let torque_off_on_exit = s
            .and_then(|s| s.torque_off_on_exit.as_ref())
            .is_none_or(|v| *v.get_ref());
        let (w, w_span) = or_default(&s.and_then(|s| s.bus_watchdog_ms.clone()), 100, &t);
        let bus_watchdog_ms: u32 = self.int(
            "safety.bus_watchdog_ms",
            (w, w_span.clone()),
            20..=2540,
            " ms",
        )?;
        if !bus_watchdog_ms.is_multiple_of(20) {
            return Err(self.err(
                w_span,
                format!(
                    "safety.bus_watchdog_ms = {w} ms is not a multiple of 20 ms, the servos' unit"
                ),
            ));
        }
        // A watchdog shorter than a few ticks would trip on ordinary jitter.
        let ticks = u64::from(bus_watchdog_ms) * u64::from(lp.rate_hz) / 1000;
        if ticks < 10 {
            return Err(self.err(w_span, format!("safety.bus_watchdog_ms = {w} ms is only {ticks} control ticks: allow at least 10")));
        }
        Ok(SafetyConfig {
            torque_off_on_exit,
            bus_watchdog_ms,
        })
    }

    /// Refuse a bus load that cannot fit the tick, pointing at the setting to change.
    fn budget(&self, raw: &RawConfig, cfg: &Settings) -> Result<()> {
        let load = cfg.bus_load();
        let Some(advice) = load.advice() else {
            return Ok(());
        };
        let lp = raw.control_loop.as_ref();
        let bus = raw.bus.as_ref();
        let writes_alone_fit = super::BusLoad {
            state_hz: 0,
            ..load
        }
        .budget()
        .fits();
        let key_span = |v: Option<Range<usize>>, table: Option<Range<usize>>| v.or(table);
        let span = if writes_alone_fit {
            key_span(
                lp.and_then(|l| l.get_ref().state_hz.as_ref().map(|s| s.span())),
                lp.map(|l| l.span()),
            )
        } else {
            key_span(
                bus.and_then(|b| b.get_ref().baud.as_ref().map(|s| s.span())),
                lp.and_then(|l| l.get_ref().rate_hz.as_ref().map(|s| s.span())),
            )
        };
        Err(self.err(span.or(bus.map(|b| b.span())).unwrap_or(0..0), advice))
    }
}
