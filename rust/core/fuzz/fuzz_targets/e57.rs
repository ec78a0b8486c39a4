#![no_main]
//! E57 stores a CRC-32C at the end of every 1024-byte page and the `e57` crate checks each one
//! before parsing anything, so almost every mutated input would stop at the checksum. The target
//! therefore pads the input to whole pages and rewrites every page's checksum first: mutations
//! then reach the XML section, the binary sections and our reader. (The checksum and truncation
//! errors themselves are covered by tests/io_e57.rs.)
mod common;

const PAGE: usize = 1024;

fn crc32c(data: &[u8]) -> u32 {
    static TABLE: std::sync::OnceLock<[u32; 256]> = std::sync::OnceLock::new();
    let t = TABLE.get_or_init(|| {
        let mut t = [0u32; 256];
        for (i, e) in t.iter_mut().enumerate() {
            let mut v = i as u32;
            for _ in 0..8 {
                v = if v & 1 == 0 { v >> 1 } else { (v >> 1) ^ 0x82F6_3B78 };
            }
            *e = v;
        }
        t
    });
    !data.iter().fold(!0u32, |c, &b| t[((c ^ b as u32) & 0xFF) as usize] ^ (c >> 8))
}

/// Pads to whole pages and writes each page's checksum (big-endian, as E57 files have it).
fn with_valid_pages(data: &[u8]) -> Vec<u8> {
    let mut d = data.to_vec();
    d.resize(d.len().div_ceil(PAGE) * PAGE, 0);
    for page in d.chunks_mut(PAGE) {
        let crc = crc32c(&page[..PAGE - 4]);
        page[PAGE - 4..].copy_from_slice(&crc.to_be_bytes());
    }
    d
}

libfuzzer_sys::fuzz_target!(|data: &[u8]| common::run(&with_valid_pages(data), asbuilt_core::io::Format::E57, "e57"));
