//! LZF decompression (the format of liblzf by Marc Lehmann, used by PCD `binary_compressed`).
//!
//! A stream is a sequence of chunks, each starting with a control byte `c`: `c < 32` is a literal
//! run of `c + 1` bytes; otherwise a back-reference of length `(c >> 5) + 2` (with `c >> 5 == 7`
//! an extra length byte is added) to offset `((c & 31) << 8 | next) + 1` bytes back. A reference
//! may overlap its own output (run-length copies).

/// Largest ratio output/input an LZF stream can reach: a 3-byte reference yields 264 bytes.
pub(crate) const MAX_RATIO: u64 = 88;

/// Decompresses `input` into `out`, which must end up exactly `out.len()` bytes long.
///
/// # Errors
/// A message with the input offset when the stream is corrupt (reference before the start,
/// truncated chunk) or does not produce exactly `out.len()` bytes.
pub(crate) fn decompress(input: &[u8], out: &mut [u8]) -> Result<(), String> {
    let (mut ip, mut op) = (0usize, 0usize);
    while ip < input.len() {
        let ctrl = input[ip] as usize;
        ip += 1;
        if ctrl < 32 {
            let len = ctrl + 1;
            if ip + len > input.len() {
                return Err(format!("literal run of {len} bytes at input byte {} passes the end", ip - 1));
            }
            if op + len > out.len() {
                return Err(format!("output longer than the declared {} bytes", out.len()));
            }
            out[op..op + len].copy_from_slice(&input[ip..ip + len]);
            ip += len;
            op += len;
        } else {
            let mut len = ctrl >> 5;
            if len == 7 {
                let Some(&extra) = input.get(ip) else {
                    return Err(format!("truncated back-reference at input byte {}", ip - 1));
                };
                len += extra as usize;
                ip += 1;
            }
            let Some(&low) = input.get(ip) else {
                return Err(format!("truncated back-reference at input byte {}", ip - 1));
            };
            ip += 1;
            len += 2;
            let back = ((ctrl & 0x1f) << 8) + low as usize + 1;
            if back > op {
                return Err(format!("back-reference before the start of the output at input byte {}", ip - 2));
            }
            if op + len > out.len() {
                return Err(format!("output longer than the declared {} bytes", out.len()));
            }
            let from = op - back;
            if back >= len {
                out.copy_within(from..from + len, op);
            } else {
                for k in 0..len {
                    out[op + k] = out[from + k];
                }
            }
            op += len;
        }
    }
    if op != out.len() {
        return Err(format!("stream gives {op} bytes, {} declared", out.len()));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn literal_and_overlapping_reference() {
        // "abc" literal, then a reference of 6 bytes 3 back ("abcabc"), then literal "z".
        let stream = [2, b'a', b'b', b'c', (4 << 5) as u8, 2, 0, b'z'];
        let mut out = [0u8; 10];
        decompress(&stream, &mut out).unwrap();
        assert_eq!(&out, b"abcabcabcz");
    }

    #[test]
    fn corrupt_streams_are_errors() {
        let mut out = [0u8; 4];
        assert!(decompress(&[5, 1, 2], &mut out).is_err());
        assert!(decompress(&[(1 << 5) as u8, 0], &mut out).is_err());
        assert!(decompress(&[0, 1], &mut out).is_err());
        assert!(decompress(&[(7 << 5) as u8], &mut out).is_err());
    }
}
