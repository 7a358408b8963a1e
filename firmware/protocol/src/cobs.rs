//! Consistent Overhead Byte Stuffing: removes every 0x00 from a frame so that
//! 0x00 can delimit frames on the serial line.

/// Worst-case encoded length of `n` raw bytes (without the delimiter).
pub const fn max_encoded_len(n: usize) -> usize {
    n + n / 254 + 1
}

/// Encodes `src` into `dst` (no delimiter). Returns the encoded length, or
/// `None` if `dst` is too small.
pub fn encode(src: &[u8], dst: &mut [u8]) -> Option<usize> {
    let mut code_pos = 0;
    let mut out = 1;
    let mut code: u8 = 1;
    if dst.is_empty() {
        return None;
    }
    for &b in src {
        if b == 0 {
            dst[code_pos] = code;
            code_pos = out;
            out += 1;
            code = 1;
        } else {
            *dst.get_mut(out)? = b;
            out += 1;
            code += 1;
            if code == 0xFF {
                dst[code_pos] = code;
                code_pos = out;
                out += 1;
                code = 1;
            }
        }
        if code_pos >= dst.len() {
            return None;
        }
    }
    dst[code_pos] = code;
    Some(out)
}

/// Decodes a COBS block (no delimiter) in place; returns the decoded length,
/// or `None` if the block is not valid COBS (a zero byte, or a code that runs
/// past the end).
pub fn decode_in_place(buf: &mut [u8]) -> Option<usize> {
    let mut read = 0;
    let mut write = 0;
    while read < buf.len() {
        let code = buf[read];
        if code == 0 {
            return None;
        }
        let end = read + code as usize;
        if end > buf.len() {
            return None;
        }
        read += 1;
        while read < end {
            let b = buf[read];
            if b == 0 {
                return None;
            }
            buf[write] = b;
            write += 1;
            read += 1;
        }
        if code != 0xFF && read < buf.len() {
            buf[write] = 0;
            write += 1;
        }
    }
    Some(write)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn known_vectors() {
        let cases: &[(&[u8], &[u8])] = &[
            (&[], &[1]),
            (&[0], &[1, 1]),
            (&[0, 0], &[1, 1, 1]),
            (&[0x11, 0x22, 0, 0x33], &[3, 0x11, 0x22, 2, 0x33]),
            (&[0x11, 0, 0, 0], &[2, 0x11, 1, 1, 1]),
        ];
        for (raw, enc) in cases {
            let mut out = [0u8; 16];
            let n = encode(raw, &mut out).unwrap();
            assert_eq!(&out[..n], *enc);
            let mut back = [0u8; 16];
            back[..n].copy_from_slice(&out[..n]);
            let m = decode_in_place(&mut back[..n]).unwrap();
            assert_eq!(&back[..m], *raw);
        }
    }

    #[test]
    fn rejects_invalid() {
        assert_eq!(decode_in_place(&mut [3, 1]), None);
        assert_eq!(decode_in_place(&mut [2, 0]), None);
        assert_eq!(decode_in_place(&mut [0]), None);
    }

    #[test]
    fn too_small_destination() {
        assert_eq!(encode(&[1, 2, 3], &mut [0u8; 3]), None);
        assert_eq!(encode(&[], &mut []), None);
    }

    proptest! {
        #[test]
        fn round_trip(raw in proptest::collection::vec(any::<u8>(), 0..700)) {
            let mut out = vec![0u8; max_encoded_len(raw.len())];
            let n = encode(&raw, &mut out).unwrap();
            prop_assert!(!out[..n].contains(&0));
            let m = decode_in_place(&mut out[..n]).unwrap();
            prop_assert_eq!(&out[..m], &raw[..]);
        }
    }
}
