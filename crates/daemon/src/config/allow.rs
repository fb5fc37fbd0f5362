//! `osc.allow`: the hosts that may send OSC, as addresses or CIDR ranges. The arm is strapped to a
//! person, so once `osc.listen` is on a network address, only the hosts listed may move it. The
//! live view's `foxglove.allow` is read the same way.

use std::fmt;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr};
use std::str::FromStr;

use serde::Serialize;

/// Hosts outside an allow list named in a WARN line each, the first time they come; from any
/// more, they are only counted, so that a host spoofing many sources cannot flood the console.
pub const FOREIGN_LOGGED: usize = 16;

/// The first [`FOREIGN_LOGGED`] hosts outside an allow list that came, each to be logged once.
#[derive(Debug, Default)]
pub struct ForeignHosts(Vec<IpAddr>);

impl ForeignHosts {
    /// Note a datagram or connection from `ip`: `None` if it is not to be logged (seen before,
    /// or the list is full), else `Some(last)`, `last` when it fills the list.
    pub fn note(&mut self, ip: IpAddr) -> Option<bool> {
        if self.0.len() >= FOREIGN_LOGGED || self.0.contains(&ip) {
            return None;
        }
        self.0.push(ip);
        Some(self.0.len() == FOREIGN_LOGGED)
    }
}

/// One entry of `osc.allow`: an address range `addr/prefix` (a lone address is `/32` or `/128`).
/// Host bits below the prefix are cleared when parsed, so `192.168.1.7/24` is `192.168.1.0/24`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IpRange {
    network: IpAddr,
    prefix: u8,
}

impl IpRange {
    /// What may send when `osc.allow` is not given: this host only (127.0.0.0/8 and ::1).
    pub const LOOPBACK: [IpRange; 2] = [
        IpRange {
            network: IpAddr::V4(Ipv4Addr::new(127, 0, 0, 0)),
            prefix: 8,
        },
        IpRange {
            network: IpAddr::V6(Ipv6Addr::LOCALHOST),
            prefix: 128,
        },
    ];

    /// Whether `ip` is in the range. An IPv4 peer reaching an IPv6 socket shows as an IPv4-mapped
    /// address (`::ffff:a.b.c.d`); it is taken as the IPv4 address it is.
    pub fn contains(&self, ip: IpAddr) -> bool {
        match (self.network, ip.to_canonical()) {
            (IpAddr::V4(n), IpAddr::V4(a)) => {
                mask(u128::from(u32::from(a)), self.prefix, 32) == u128::from(u32::from(n))
            }
            (IpAddr::V6(n), IpAddr::V6(a)) => {
                mask(u128::from(a), self.prefix, 128) == u128::from(n)
            }
            _ => false,
        }
    }
}

/// `bits` (an address of `width` bits) with all but its first `prefix` bits cleared.
fn mask(bits: u128, prefix: u8, width: u8) -> u128 {
    let host = u32::from(width - prefix);
    bits.checked_shr(host)
        .unwrap_or(0)
        .checked_shl(host)
        .unwrap_or(0)
}

impl FromStr for IpRange {
    type Err = String;

    /// `a.b.c.d`, `a.b.c.d/n` (n 0..=32), an IPv6 address, or one with `/n` (n 0..=128).
    fn from_str(s: &str) -> Result<Self, String> {
        let (addr, prefix) = match s.split_once('/') {
            Some((a, p)) => (a, Some(p)),
            None => (s, None),
        };
        let ip: IpAddr = addr
            .parse()
            .map_err(|_| format!("\"{addr}\" is not an IP address"))?;
        let width = if ip.is_ipv4() { 32 } else { 128 };
        let prefix = match prefix {
            None => width,
            Some(p) => p
                .parse::<u8>()
                .ok()
                .filter(|p| *p <= width)
                .ok_or_else(|| {
                    format!("\"{s}\": \"/{p}\" is not a prefix length of 0..={width}")
                })?,
        };
        let network = match ip {
            IpAddr::V4(a) => IpAddr::V4(Ipv4Addr::from(
                mask(u128::from(u32::from(a)), prefix, 32) as u32
            )),
            IpAddr::V6(a) => IpAddr::V6(Ipv6Addr::from(mask(u128::from(a), prefix, 128))),
        };
        Ok(IpRange { network, prefix })
    }
}

impl fmt::Display for IpRange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.network, self.prefix)
    }
}

impl Serialize for IpRange {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_foreign_host_is_logged_once_and_only_the_first_sixteen() {
        let mut hosts = ForeignHosts::default();
        let ip = |i: u8| IpAddr::from([127, 0, 1, i]);
        let mut logged = Vec::new();
        for round in 0..3 {
            for i in 0..40 {
                if let Some(last) = hosts.note(ip(i)) {
                    logged.push((round, i, last));
                }
            }
        }
        let expected: Vec<(i32, u8, bool)> = (0..FOREIGN_LOGGED as u8)
            .map(|i| (0, i, usize::from(i) + 1 == FOREIGN_LOGGED))
            .collect();
        assert_eq!(logged, expected);
    }

    fn r(s: &str) -> IpRange {
        s.parse().unwrap()
    }

    fn ip(s: &str) -> IpAddr {
        s.parse().unwrap()
    }

    #[test]
    fn a_lone_address_is_itself_only() {
        let one = r("127.0.0.1");
        assert_eq!(one.to_string(), "127.0.0.1/32");
        assert!(one.contains(ip("127.0.0.1")));
        assert!(!one.contains(ip("127.0.0.2")));
        assert!(r("::1").contains(ip("::1")));
        assert!(!r("::1").contains(ip("::2")));
    }

    #[test]
    fn ranges_hold_their_prefix_and_clear_host_bits() {
        let lan = r("192.168.1.77/24");
        assert_eq!(lan.to_string(), "192.168.1.0/24");
        assert!(lan.contains(ip("192.168.1.0")));
        assert!(lan.contains(ip("192.168.1.255")));
        assert!(!lan.contains(ip("192.168.2.1")));
        assert!(!lan.contains(ip("192.168.0.255")));
        let odd = r("10.0.0.0/23");
        assert!(odd.contains(ip("10.0.1.200")));
        assert!(!odd.contains(ip("10.0.2.0")));
        let v6 = r("fd00:1::5/64");
        assert_eq!(v6.to_string(), "fd00:1::/64");
        assert!(v6.contains(ip("fd00:1::ffff:1")));
        assert!(!v6.contains(ip("fd00:2::1")));
    }

    #[test]
    fn zero_prefix_is_everything_of_its_family() {
        assert!(r("0.0.0.0/0").contains(ip("203.0.113.9")));
        assert!(!r("0.0.0.0/0").contains(ip("2001:db8::1")));
        assert!(r("::/0").contains(ip("2001:db8::1")));
    }

    #[test]
    fn ipv4_mapped_peers_match_ipv4_ranges() {
        assert!(r("192.168.1.0/24").contains(ip("::ffff:192.168.1.20")));
        assert!(!r("192.168.1.0/24").contains(ip("::ffff:192.168.2.20")));
    }

    #[test]
    fn loopback_default_is_this_host() {
        let allowed = |s: &str| IpRange::LOOPBACK.iter().any(|r| r.contains(ip(s)));
        assert!(allowed("127.0.0.1") && allowed("127.255.0.3") && allowed("::1"));
        assert!(!allowed("192.168.1.1") && !allowed("::2") && !allowed("0.0.0.0"));
    }

    #[test]
    fn bad_entries_say_why() {
        for (s, why) in [
            ("localhost", "not an IP address"),
            ("10.0.0.0/33", "0..=32"),
            ("::/129", "0..=128"),
            ("10.0.0.0/x", "prefix length"),
            ("10.0.0.0/", "prefix length"),
            ("", "not an IP address"),
        ] {
            let e = s.parse::<IpRange>().unwrap_err();
            assert!(e.contains(why), "{s:?}: {e}");
        }
    }
}
