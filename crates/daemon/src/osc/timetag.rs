//! OSC timetags (NTP format) to Unix nanoseconds, by hand: rosc's `SystemTime` conversion panics
//! on the 'immediately' tag (0, 1) and on any time before 1970.

use rosc::OscTime;

/// Seconds from the NTP epoch (1900) to the Unix epoch (1970), RFC 5905.
const NTP_UNIX_OFFSET_S: i64 = 2_208_988_800;

/// When a message should take effect.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Due {
    /// Now: a bare message, or a bundle tagged 'immediately'.
    Now,
    /// At this time (ns since the Unix epoch); 0 for anything before 1970.
    At(u64),
}

impl Due {
    /// The effective time of an element of a bundle tagged `tag` inside an enclosing `self`: an
    /// 'immediately' tag inherits the enclosing bundle's time.
    pub fn inner(self, tag: OscTime) -> Due {
        match to_unix_ns(tag) {
            None => self,
            Some(t) => Due::At(t),
        }
    }
}

/// A timetag as ns since the Unix epoch; `None` for 'immediately' (seconds 0, fraction 1).
///
/// NTP seconds wrap in 2036; per RFC 4330 section 3 a tag with the top bit clear is taken to be in
/// the era after the wrap (2036-2104), so tags stay monotonic across it. Tags before 1970 give 0.
pub fn to_unix_ns(tag: OscTime) -> Option<u64> {
    if tag.seconds == 0 && tag.fractional == 1 {
        return None;
    }
    let era_offset = if tag.seconds & 0x8000_0000 == 0 {
        1_i64 << 32
    } else {
        0
    };
    let unix_s = i64::from(tag.seconds) + era_offset - NTP_UNIX_OFFSET_S;
    if unix_s < 0 {
        return Some(0);
    }
    let frac_ns = (u64::from(tag.fractional) * 1_000_000_000) >> 32;
    Some(unix_s as u64 * 1_000_000_000 + frac_ns)
}

/// The timetag of a Unix time in ns (the inverse of [`to_unix_ns`], to within 1 ns), for senders
/// and tests.
pub fn from_unix_ns(unix_ns: u64) -> OscTime {
    let secs = unix_ns / 1_000_000_000;
    let ns = unix_ns % 1_000_000_000;
    let ntp = (secs as i64 + NTP_UNIX_OFFSET_S) as u64;
    // Round up so that the conversion back (which truncates) returns the same ns.
    let fractional = ((ns << 32).div_ceil(1_000_000_000)) as u32;
    OscTime {
        seconds: ntp as u32,
        fractional,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn immediately_is_none() {
        assert_eq!(
            to_unix_ns(OscTime {
                seconds: 0,
                fractional: 1
            }),
            None
        );
        assert_eq!(
            Due::At(5).inner(OscTime {
                seconds: 0,
                fractional: 1
            }),
            Due::At(5)
        );
    }

    #[test]
    fn known_instants() {
        // 1970-01-01: NTP 2208988800.
        assert_eq!(
            to_unix_ns(OscTime {
                seconds: 2_208_988_800,
                fractional: 0
            }),
            Some(0)
        );
        // Half a second later.
        assert_eq!(
            to_unix_ns(OscTime {
                seconds: 2_208_988_800,
                fractional: 1 << 31
            }),
            Some(500_000_000)
        );
        // Before 1970 (top bit set, 1968-1970): clamped to 0.
        assert_eq!(
            to_unix_ns(OscTime {
                seconds: 0x8000_0000,
                fractional: 0
            }),
            Some(0)
        );
        // Just after the 2036 wrap: 2^32 - offset seconds.
        let wrap = (1u64 << 32) - 2_208_988_800;
        assert_eq!(
            to_unix_ns(OscTime {
                seconds: 0,
                fractional: 0
            }),
            Some(wrap * 1_000_000_000)
        );
        assert_eq!(
            to_unix_ns(OscTime {
                seconds: u32::MAX,
                fractional: 0
            }),
            Some((wrap - 1) * 1_000_000_000)
        );
    }

    #[test]
    fn round_trips_to_the_nanosecond() {
        for ns in [
            0u64,
            1,
            999_999_999,
            1_765_000_000_123_456_789,
            2_085_978_495_999_999_999,
        ] {
            assert_eq!(to_unix_ns(from_unix_ns(ns)), Some(ns), "{ns}");
        }
    }
}
