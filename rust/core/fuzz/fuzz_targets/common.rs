//! Shared body of the fuzz targets: the readers take a path, so each input is written to a
//! per-process file (in /dev/shm when it exists) and read back with the format forced.
use asbuilt_core::io::{read_cloud, Format, ReadParams};
use std::panic::PanicHookInfo;
use std::path::PathBuf;
use std::sync::Once;

fn scratch(ext: &str) -> PathBuf {
    let dir = if std::path::Path::new("/dev/shm").is_dir() { PathBuf::from("/dev/shm") } else { std::env::temp_dir() };
    dir.join(format!("asbuilt_fuzz_{}.{ext}", std::process::id()))
}

/// The one third-party panic that is not a finding: `laz`'s arithmetic decoder checks with a
/// `debug_assert!` that a decoded 16-bit symbol is in range (`ArithmeticDecoder::read_short`,
/// src/decoders.rs). Corrupt compressed bytes break that (artifact crash-b3f171cd…); whether
/// they do is only known by decoding them, so our reader cannot reject the input beforehand.
/// Without debug assertions (our release builds) `laz` truncates the symbol and decodes
/// garbage; with them (tests, fuzzing) the panic is caught by `io::las` and becomes a parse
/// error naming the point (tests/issue_3_laz_corrupt_point_data.rs). libFuzzer's panic hook
/// aborts before our `catch_unwind` runs, so this exact assertion is let through to it.
fn known_laz_symbol_assert(info: &PanicHookInfo) -> bool {
    let Some(loc) = info.location() else { return false };
    let file = loc.file().replace('\\', "/");
    file.contains("/laz-")
        && file.ends_with("src/decoders.rs")
        && info.payload().downcast_ref::<&str>() == Some(&"assertion failed: sym < (1 << 16)")
}

/// Wraps libFuzzer's aborting panic hook (installed before the first input) once.
fn filter_known_panics() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let abort_hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !known_laz_symbol_assert(info) {
                abort_hook(info)
            }
        }));
    });
}

/// Reads `data` as `format`: any `Err` is fine, a panic or an abort is a finding.
pub fn run(data: &[u8], format: Format, ext: &str) {
    filter_known_panics();
    let path = scratch(ext);
    if std::fs::write(&path, data).is_err() {
        return;
    }
    let params = ReadParams { format: Some(format), ..Default::default() };
    if let Ok(l) = read_cloud(&path, &params) {
        l.cloud.validate().expect("a loaded cloud is consistent");
        assert_eq!(l.cloud.len() + l.dropped_invalid + l.dropped_non_finite, l.records, "counts add up");
    }
}
