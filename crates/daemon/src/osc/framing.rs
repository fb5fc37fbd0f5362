//! Splitting a datagram into its messages: bundles are unpacked here, iteratively bounded to
//! [`MAX_DEPTH`] levels, before any message reaches rosc. rosc's own bundle decoder recurses once
//! per level without a bound (a 64 KB datagram can nest about 3000 bundles) and silently drops a
//! malformed element of a nested bundle; walking the framing ourselves bounds the stack, attributes
//! every error, and hands rosc single messages only.

use rosc::OscTime;

use super::timetag::Due;
use crate::rejection::Rejection;

/// Deepest bundle nesting accepted (a bare message is depth 0).
pub const MAX_DEPTH: usize = 16;
/// Most messages accepted in one datagram.
pub const MAX_MESSAGES: usize = 256;

/// One message of a datagram: its bytes and when it is due.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Element<'a> {
    /// The message, starting with its address.
    pub bytes: &'a [u8],
    /// Its bundle's effective timetag.
    pub due: Due,
}

/// Split `datagram` into messages; the whole datagram is refused (bundles are atomic) if any
/// framing is wrong.
pub fn split(datagram: &[u8]) -> Result<Vec<Element<'_>>, Rejection> {
    let mut out = Vec::new();
    walk(datagram, 0, Due::Now, &mut out)?;
    Ok(out)
}

fn be_u32(b: &[u8]) -> u32 {
    u32::from_be_bytes([b[0], b[1], b[2], b[3]])
}

fn walk<'a>(
    bytes: &'a [u8],
    depth: usize,
    due: Due,
    out: &mut Vec<Element<'a>>,
) -> Result<(), Rejection> {
    match bytes.first() {
        None => Err(Rejection::EmptyPacket),
        Some(b'/') => {
            if out.len() == MAX_MESSAGES {
                return Err(Rejection::TooManyMessages { max: MAX_MESSAGES });
            }
            out.push(Element { bytes, due });
            Ok(())
        }
        Some(b'#') if bytes.starts_with(b"#bundle\0") => {
            if depth == MAX_DEPTH {
                return Err(Rejection::TooDeep { max: MAX_DEPTH });
            }
            if bytes.len() < 16 {
                return Err(Rejection::ShortBundle { len: bytes.len() });
            }
            let tag = OscTime {
                seconds: be_u32(&bytes[8..]),
                fractional: be_u32(&bytes[12..]),
            };
            let due = due.inner(tag);
            let mut rest = &bytes[16..];
            while !rest.is_empty() {
                if rest.len() < 4 {
                    return Err(Rejection::StrayBytes { len: rest.len() });
                }
                let size = be_u32(rest) as usize;
                rest = &rest[4..];
                if size == 0 || !size.is_multiple_of(4) {
                    return Err(Rejection::ElementSize { size });
                }
                if size > rest.len() {
                    return Err(Rejection::ElementTooLong {
                        size,
                        left: rest.len(),
                    });
                }
                walk(&rest[..size], depth + 1, due, out)?;
                rest = &rest[size..];
            }
            Ok(())
        }
        Some(_) => Err(Rejection::NotOsc),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rosc::{encoder, OscBundle, OscMessage, OscPacket};

    fn msg(addr: &str) -> OscPacket {
        OscPacket::Message(OscMessage {
            addr: addr.into(),
            args: vec![],
        })
    }

    fn bundle(tag: (u32, u32), content: Vec<OscPacket>) -> OscPacket {
        OscPacket::Bundle(OscBundle {
            timetag: tag.into(),
            content,
        })
    }

    #[test]
    fn nested_bundles_flatten_in_order_with_inherited_times() {
        let inner = bundle((0, 1), vec![msg("/b"), msg("/c")]);
        let later = bundle((2_208_988_801, 0), vec![msg("/d")]);
        let p = bundle((2_208_988_800, 0), vec![msg("/a"), inner, later]);
        let bytes = encoder::encode(&p).unwrap();
        let els = split(&bytes).unwrap();
        let got: Vec<(u8, Due)> = els.iter().map(|e| (e.bytes[1], e.due)).collect();
        assert_eq!(
            got,
            [
                (b'a', Due::At(0)),
                (b'b', Due::At(0)),
                (b'c', Due::At(0)),
                (b'd', Due::At(1_000_000_000))
            ]
        );
    }

    #[test]
    fn depth_is_bounded() {
        let mut p = msg("/x");
        for _ in 0..MAX_DEPTH {
            p = bundle((0, 1), vec![p]);
        }
        assert_eq!(split(&encoder::encode(&p).unwrap()).unwrap().len(), 1);
        let p = bundle((0, 1), vec![p]);
        let e = split(&encoder::encode(&p).unwrap()).unwrap_err();
        assert_eq!(e, Rejection::TooDeep { max: MAX_DEPTH });
    }

    #[test]
    fn bad_framing_is_refused() {
        let good = encoder::encode(&bundle((0, 1), vec![msg("/a")])).unwrap();
        assert!(split(&good[..good.len() - 4])
            .unwrap_err()
            .to_string()
            .contains("claims"));
        let mut odd = good.clone();
        odd[19] = 3;
        assert!(split(&odd)
            .unwrap_err()
            .to_string()
            .contains("multiple of 4"));
        assert!(split(b"#bundle\0\0\0")
            .unwrap_err()
            .to_string()
            .contains("16-byte header"));
        assert!(split(b"xyz\0").unwrap_err().to_string().contains("neither"));
        assert!(split(b"").is_err());
    }
}
