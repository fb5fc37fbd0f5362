//! CRC-16 of Protocol 2.0 (polynomial 0x8005, init 0, no reflection, no final XOR: CRC-16/BUYPASS).
//!
//! Computed with eight tables ("slicing by 8") so that long buffers run well above 1 GB/s; short
//! packets take the one-table path. The tables are built at compile time.

const POLY: u16 = 0x8005;

const fn base_table() -> [u16; 256] {
    let mut t = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = (i as u16) << 8;
        let mut b = 0;
        while b < 8 {
            c = if c & 0x8000 != 0 {
                (c << 1) ^ POLY
            } else {
                c << 1
            };
            b += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
}

const fn sliced_tables() -> [[u16; 256]; 8] {
    let base = base_table();
    let mut t = [[0u16; 256]; 8];
    t[0] = base;
    let mut k = 1;
    while k < 8 {
        let mut i = 0;
        while i < 256 {
            let prev = t[k - 1][i];
            t[k][i] = (prev << 8) ^ base[(prev >> 8) as usize];
            i += 1;
        }
        k += 1;
    }
    t
}

/// `TABLES[k][b]`: the CRC contribution of byte `b` followed by `k` zero bytes.
static TABLES: [[u16; 256]; 8] = sliced_tables();

/// Continue a CRC over `data` from the running value `crc` (start with 0 for a new packet).
///
/// Running CRCs matter for fast-read replies, whose per-servo blocks each carry the CRC of
/// everything since the header.
#[inline]
pub fn update(crc: u16, data: &[u8]) -> u16 {
    let t = &TABLES;
    let mut crc = crc;
    let mut chunks = data.chunks_exact(8);
    for c in &mut chunks {
        let x0 = c[0] ^ (crc >> 8) as u8;
        let x1 = c[1] ^ crc as u8;
        crc = t[7][x0 as usize]
            ^ t[6][x1 as usize]
            ^ t[5][c[2] as usize]
            ^ t[4][c[3] as usize]
            ^ t[3][c[4] as usize]
            ^ t[2][c[5] as usize]
            ^ t[1][c[6] as usize]
            ^ t[0][c[7] as usize];
    }
    for &b in chunks.remainder() {
        crc = (crc << 8) ^ t[0][((crc >> 8) as u8 ^ b) as usize];
    }
    crc
}

/// The CRC of a whole buffer (from the first header byte up to the last parameter).
#[inline]
pub fn checksum(data: &[u8]) -> u16 {
    update(0, data)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Bit-by-bit reference straight from the polynomial definition.
    fn bitwise(data: &[u8]) -> u16 {
        let mut c: u16 = 0;
        for &b in data {
            c ^= u16::from(b) << 8;
            for _ in 0..8 {
                c = if c & 0x8000 != 0 {
                    (c << 1) ^ POLY
                } else {
                    c << 1
                };
            }
        }
        c
    }

    #[test]
    fn check_value_of_the_catalogue() {
        assert_eq!(checksum(b"123456789"), 0xFEE8);
    }

    proptest! {
        #[test]
        fn sliced_equals_bitwise(data in proptest::collection::vec(any::<u8>(), 0..100), split in 0usize..100) {
            prop_assert_eq!(checksum(&data), bitwise(&data));
            let s = split.min(data.len());
            prop_assert_eq!(update(checksum(&data[..s]), &data[s..]), bitwise(&data));
        }
    }
}
