//! Regression (issue 26, item 8): PDAL's `simple-laszip-compressor-version-1.2r0.laz` (LASzip
//! 1.2r0, the old *pointwise* compressor, valid) made the `laz` decoder panic; the panic was
//! caught, but its backtrace was printed (twice: once per decoding attempt) and the message
//! blamed corrupt data. The cause: the pointwise compressor writes chunk size 0 (it has no
//! chunks), which `laz` 0.13 takes for "variable-size chunks", and then panics on the missing
//! chunk table. The reader now shows `laz` a fixed chunk size for pointwise data (`laz` reads a
//! pointwise stream as one chunk whatever the size), and the file reads, without any panic on
//! the way, as the same 1065 points as `simple.las`.
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use asbuilt_core::io::{read_cloud, ReadParams};

static PANICS: AtomicUsize = AtomicUsize::new(0);

#[test]
fn pointwise_laz_is_read_without_a_panic() {
    let f = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/corpora/PDAL+PDAL/test/data/laz/simple-laszip-compressor-version-1.2r0.laz");
    if !f.exists() {
        eprintln!("SKIPPED: {} absent", f.display());
        return;
    }
    // Any panic, even one caught inside the reader, runs the hook (which prints the backtrace).
    let old = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {
        PANICS.fetch_add(1, Ordering::SeqCst);
    }));
    let r = read_cloud(&f, &ReadParams::default());
    std::panic::set_hook(old);
    assert_eq!(PANICS.load(Ordering::SeqCst), 0, "the reader panicked (caught or not): {r:?}");
    let l = r.unwrap_or_else(|e| panic!("{e}"));
    // The same points (and intensities) as simple.las, which it compresses.
    let las = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/las/simple.las");
    let las = read_cloud(las, &ReadParams::default()).unwrap();
    assert_eq!(l.cloud.points, las.cloud.points);
    assert_eq!(l.cloud.intensity, las.cloud.intensity);
    assert_eq!(l.cloud.colors, las.cloud.colors);
}
