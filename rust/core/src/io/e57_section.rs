//! How many records an E57 compressed-vector section holds, counted from its packets, to find a
//! `recordCount` lower than the data (the readers, libE57Format and the `e57` crate alike, read
//! `recordCount` records and ignore the rest).
//!
//! The section (ASTM E2807 §9.4) starts with a 32-byte header: id 1, logical length, physical
//! offsets of the data and index packets. A data packet is `[type 1][flags][length − 1: u16]
//! [bytestream count: u16][buffer length: u16 × count]` then the buffers; index (type 0) and
//! ignored (type 2) packets are skipped by their length. The bytes of one field's bytestream,
//! summed over the packets, give the values stored: 8 per `Double`, 4 per `Single`, and for
//! integers the bits of `max − min + 1` each.
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};

/// Pages are 1024 bytes, the last 4 a CRC (the only page size the `e57` crate reads).
const PAGE: u64 = 1024;
const PAGE_DATA: u64 = PAGE - 4;

/// Reads `out.len()` bytes from logical offset `at` (CRCs skipped), or fails.
fn read_logical(file: &mut File, mut at: u64, out: &mut [u8]) -> std::io::Result<()> {
    let mut done = 0;
    while done < out.len() {
        let (page, off) = (at / PAGE_DATA, at % PAGE_DATA);
        let n = ((PAGE_DATA - off) as usize).min(out.len() - done);
        file.seek(SeekFrom::Start(page * PAGE + off))?;
        file.read_exact(&mut out[done..done + n])?;
        done += n;
        at += n as u64;
    }
    Ok(())
}

fn logical(physical: u64) -> u64 {
    physical - (physical / PAGE) * 4
}

/// Values of one field that a bytestream of `bytes` bytes holds, and how many of them may be
/// padding, for the field's type; `None` when it cannot tell (a constant integer takes no
/// bits). Floats are stored whole; bit-packed integers end padded to the packer's word (up to
/// 64 bits: libE57Format's 21- and 24-bit bunnies carry one value's worth).
fn values_in(data_type: &e57::RecordDataType, bytes: u64) -> Option<(u64, u64)> {
    use e57::RecordDataType as T;
    let bits = match data_type {
        T::Double { .. } => return Some((bytes / 8, 0)),
        T::Single { .. } => return Some((bytes / 4, 0)),
        T::ScaledInteger { min, max, .. } | T::Integer { min, max } => {
            let range = (*max as i128 - *min as i128 + 1).max(1) as u128;
            let bits = 128 - (range - 1).leading_zeros() as u64;
            if bits == 0 {
                return None;
            }
            bits
        }
    };
    Some((bytes * 8 / bits, 64 / bits))
}

/// Records stored in the section at physical offset `section`, counted on field `field`
/// (prototype index) of type `data_type`; `None` when the packets cannot be walked or the
/// field's type cannot tell. The count may exceed the true one by the returned slack.
pub(crate) fn stored_records(
    file: &mut File,
    section: u64,
    field: usize,
    data_type: &e57::RecordDataType,
) -> Option<(u64, u64)> {
    let start = logical(section);
    let mut head = [0u8; 32];
    read_logical(file, start, &mut head).ok()?;
    if head[0] != 1 {
        return None;
    }
    let u64_at = |b: &[u8], k: usize| u64::from_le_bytes(b[k..k + 8].try_into().unwrap_or([0; 8]));
    let end = start.checked_add(u64_at(&head, 8))?;
    let mut at = logical(u64_at(&head, 16));
    let mut bytes = 0u64;
    // A packet is at least 4 bytes; a section cannot hold more packets than that allows.
    let mut left = (end.saturating_sub(at) / 4).min(1 << 24);
    while at < end && left > 0 {
        left -= 1;
        let mut p = [0u8; 6];
        read_logical(file, at, &mut p).ok()?;
        let len = u16::from_le_bytes([p[2], p[3]]) as u64 + 1;
        if p[0] == 1 {
            let count = u16::from_le_bytes([p[4], p[5]]) as usize;
            if field >= count {
                return None;
            }
            let mut sizes = vec![0u8; 2 * count];
            read_logical(file, at + 6, &mut sizes).ok()?;
            bytes += u16::from_le_bytes([sizes[2 * field], sizes[2 * field + 1]]) as u64;
        } else if p[0] > 2 {
            return None;
        }
        at += len;
    }
    values_in(data_type, bytes)
}
