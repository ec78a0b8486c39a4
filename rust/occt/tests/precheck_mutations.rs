//! The BREP and IGES pre-checks on mutated real files, as the fuzz targets in `rust/occt/fuzz`
//! do but on stable Rust and with a fixed seed: no panic, and each verdict agrees with a naive
//! reading of the bytes. Pure Rust: OCCT never sees these inputs.
use std::path::PathBuf;

use asbuilt_occt::precheck::{
    check_brep_counts, check_iges_complete, BrepPrecheckError, IgesPrecheckError, BREP_TABLES,
};

fn seed(name: &str) -> Vec<u8> {
    std::fs::read(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds").join(name)).unwrap()
}

/// SplitMix64: a seeded generator with no dependency.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// One to four random edits of `data`: byte flips, digit runs, table words, deletions,
/// duplications, truncations and line-break changes.
fn mutate(data: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut d = data.to_vec();
    for _ in 0..1 + rng.below(4) {
        let at = rng.below(d.len() + 1);
        match rng.below(8) {
            0 if !d.is_empty() => {
                let i = at.min(d.len() - 1);
                d[i] = rng.next() as u8;
            }
            1 => {
                let digits: Vec<u8> = (0..1 + rng.below(25)).map(|_| b'0' + rng.below(10) as u8).collect();
                d.splice(at..at, digits);
            }
            2 => {
                let (name, _) = BREP_TABLES[rng.below(BREP_TABLES.len())];
                let word = format!("\n{name} {}\n", rng.next() >> rng.below(64));
                d.splice(at..at, word.into_bytes());
            }
            3 => {
                let end = (at + rng.below(200)).min(d.len());
                d.drain(at..end);
            }
            4 => {
                let end = (at + rng.below(200)).min(d.len());
                let copy = d[at..end].to_vec();
                d.splice(at..at, copy);
            }
            5 => d.truncate(at),
            6 => d.insert(at, b"\r\n \x0b"[rng.below(4)]),
            _ => d.insert(at, b"TSDPG"[rng.below(5)]),
        }
    }
    d
}

fn check_brep_verdict(data: &[u8]) {
    if let Err(e) = check_brep_counts(data) {
        assert!(!e.to_string().is_empty());
        if let BrepPrecheckError::CountTooLarge { count, remaining, min_entry_bytes, .. } = e {
            assert!(remaining < data.len());
            let digits: String = count.chars().filter(char::is_ascii_digit).collect();
            if digits.len() < 30 {
                let n: u128 = digits.parse().unwrap();
                assert!(n * min_entry_bytes as u128 > remaining as u128);
            }
        }
    }
}

fn check_iges_verdict(data: &[u8]) {
    let has_t = data
        .split(|&b| b == b'\n')
        .chain(if data.contains(&b'\n') { None } else { Some(data.chunks(80)) }.into_iter().flatten())
        .any(|r| r.get(72).map(u8::to_ascii_uppercase) == Some(b'T'));
    match check_iges_complete(data) {
        Ok(()) => {}
        Err(IgesPrecheckError::MissingTerminate { .. }) => assert!(!has_t),
        Err(IgesPrecheckError::CountShort { declared, found, .. }) => assert!(has_t && (found as u64) < declared),
    }
}

#[test]
fn mutated_breps_never_panic_and_refuse_only_impossible_counts() {
    let mut rng = Rng(265);
    for name in ["box_with_hole.brep", "box_with_meshes.brep"] {
        let brep = seed(name);
        assert_eq!(check_brep_counts(&brep), Ok(()), "{name}");
        for _ in 0..10_000 {
            check_brep_verdict(&mutate(&brep, &mut rng));
        }
    }
}

#[test]
fn mutated_iges_never_panic_and_refuse_only_missing_records() {
    let iges = seed("box_with_hole.iges");
    assert_eq!(check_iges_complete(&iges), Ok(()));
    let mut rng = Rng(266);
    let mut refused = 0;
    for _ in 0..5_000 {
        let m = mutate(&iges, &mut rng);
        check_iges_verdict(&m);
        refused += usize::from(check_iges_complete(&m).is_err());
    }
    // Truncations and deletions are a good share of the edits: many must be caught.
    assert!(refused > 500, "only {refused} of 5000 mutants refused");
}
