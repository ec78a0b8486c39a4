//! Issue 26: the third-party point-cloud corpora in `../shared/data/corpora/` (PDAL, PCL,
//! libE57Format, the e57 crate, laspy, laz-rs; origin and licence in its README) are read as
//! the mature readers read them.
//!
//! The test walks the whole folder: every file must have a row in `counts.csv` and every row a
//! file. Where `counts.csv` names a mature reader (laspy 2.7 + lazrs for LAS/LAZ, pye57 /
//! libE57Format for E57), AsBuilt must give its count, or refuse where it refused (`error`),
//! unless the file is in [`DEVIATIONS`], which states what AsBuilt does instead and why. Files
//! no mature reader was run on have AsBuilt's own behaviour stated in [`OURS`].
//!
//! Counts: the mature readers return every record (pye57's `read_scan_raw` keeps the records an
//! E57 flags invalid, PCL keeps the NaN points of an organised PCD), while AsBuilt drops those;
//! so AsBuilt's comparable number is [`Loaded::records`] (all records), and the points it keeps
//! (`cloud.len()`) are stated alongside in the tables below.
//!
//! The folder is located relative to the repository (`../shared/data/corpora` from the repo
//! root; CI has it at the same place). When it is absent the test says so and passes.
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use asbuilt_core::io::{read_cloud, Loaded, ReadParams};

/// What AsBuilt does with a file.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Outcome {
    /// Read: comparable count (E57: all records), valid points.
    Read(usize, usize),
    /// Refused with an error whose message contains this text.
    Refused(&'static str),
}
use Outcome::{Read, Refused};

/// Files where AsBuilt differs from the mature reader on purpose: (file, outcome, why).
const DEVIATIONS: &[(&str, Outcome, &str)] = &[
    (
        "PDAL+PDAL/test/data/las/1.2-with-color-clipped.las",
        Refused("1065 points × 34 bytes"),
        "truncated: 1064 of the 1065 declared points present. laspy reads the 1064 and logs an \
         error; PDAL refuses (its own test expects the refusal); AsBuilt refuses, naming the bytes \
         missing, as for every truncated PLY/PCD/E57",
    ),
    (
        "PDAL+PDAL/test/data/las/permutations/1.2-no-points.las",
        Refused("1065 points × 34 bytes"),
        "truncated: the header declares 1065 points and the file ends at the point data. laspy \
         returns 0 points and logs an error; AsBuilt refuses (a truncated file, not an empty one)",
    ),
    (
        "asmaloney+libE57Format-test-data/3rdParty/las2e57/ColourRepresentation.e57",
        Read(153, 153),
        "written by las2e57: the root has no `images2D` (as las2e57_no_images_tag.e57) and no \
         colour limits; pye57 fails on it. AsBuilt reads the points, colours scaled by the \
         prototype's 0–65535 range",
    ),
    (
        "cry-inc+e57/testdata/las2e57_no_images_tag.e57",
        Read(153, 153),
        "the root lacks `images2D` (required by the standard; the e57 crate's test of tolerating \
         it); pye57 fails on it. AsBuilt reads no images, so it reads the points",
    ),
    (
        "cry-inc+e57/testdata/empty_pc.e57",
        Read(0, 0),
        "a scan with 0 records: pye57 fails on the empty buffers; AsBuilt reads an empty cloud \
         with the warning `the file holds no points` (every stage then refuses too few points)",
    ),
];

/// AsBuilt's behaviour on the files no mature reader was run on: (file, outcome, note).
const OURS: &[(&str, Outcome, &str)] = &[
    (
        "PDAL+PDAL/test/data/las/garbage_nVariableLength.las",
        Refused("719 points × 20 bytes from byte 227 need 14607 bytes; the file has 14601"),
        "a garbage VLR count (ignored: no VLR fits before the points) and 718.7 records for 719: truncated",
    ),
    ("PDAL+PDAL/test/data/laz/simple-laszip-compressor-version-1.2r0.laz", Read(1065, 1065), "pointwise LASzip 1.2r0: simple.las's points"),
    ("PDAL+PDAL/test/data/pcd/autzen-utm.pcd", Read(1065, 1065), "upper-case X Y Z fields"),
    ("PDAL+PDAL/test/data/pcd/missingheader.pcd", Refused("unknown PCD header keyword `289814.15`: not a PCD file"), "no header"),
    (
        "PDAL+PDAL/test/data/pcd/utm17_comma.pcd",
        Refused("`289814.15,4320978.61,170.76` is not a number (field `X`)"),
        "commas are not PCD separators; PDAL's test expects the refusal",
    ),
    ("PDAL+PDAL/test/data/pcd/utm17_space.pcd", Read(10, 10), "upper-case X Y Z fields"),
    ("PDAL+PDAL/test/data/pcd/utm17_tab.pcd", Read(10, 10), "upper-case X Y Z fields, tab separated"),
    ("PDAL+PDAL/test/data/ply/issue_2421.ply", Read(1, 1), ""),
    ("PDAL+PDAL/test/data/ply/mesh.ply", Read(4, 4), "the vertices of a mesh"),
    ("PDAL+PDAL/test/data/ply/mesh_fixed.ply", Read(4, 4), "the vertices of a mesh"),
    ("PDAL+PDAL/test/data/ply/no_vertex.ply", Refused("header declares no `vertex` element"), "`ply ` magic, no vertices"),
    ("PDAL+PDAL/test/data/ply/simple_binary.ply", Read(3, 3), ""),
    ("PDAL+PDAL/test/data/ply/simple_text.ply", Read(3, 3), "`ply ` magic line with a trailing space"),
    (
        "PDAL+PDAL/test/data/ply/sized_dims.ply",
        Refused("element `vertex` has no scalar property `z`"),
        "no z: PDAL reads it with z missing, AsBuilt needs x, y and z",
    ),
    ("PDAL+PDAL/test/data/ply/text_extradim.ply", Read(1, 1), ""),
    (
        "PDAL+PDAL/test/data/ply/unsized_dims.ply",
        Refused("element `vertex` has no scalar property `z`"),
        "no z: PDAL reads it with z missing, AsBuilt needs x, y and z",
    ),
    ("PDAL+PDAL/test/data/pts/autzen.pts", Read(10, 10), ""),
    ("PDAL+PDAL/test/data/pts/bunny_8.pts", Read(8, 8), ""),
    ("PDAL+PDAL/test/data/pts/site_56_8.pts", Read(8, 8), ""),
    ("PDAL+PDAL/test/data/pts/test.pts", Read(19, 19), ""),
    ("PDAL+PDAL/test/data/ptx/1.2-with-color.ptx", Read(1065, 1065), ""),
    ("PDAL+PDAL/test/data/ptx/complex-transform.ptx", Read(12, 4), "8 of the 12 grid points are `0 0 0` (no return): dropped"),
    ("PDAL+PDAL/test/data/ptx/multiple-and-transform.ptx", Read(8, 8), "two scans"),
    ("PDAL+PDAL/test/data/ptx/no-color.ptx", Read(15, 15), ""),
    ("PointCloudLibrary+pcl/test/2d/lena.pcd", Read(65536, 65536), ""),
    ("PointCloudLibrary+pcl/test/brisk_keypoints_gt.pcd", Read(1860, 1860), ""),
    ("PointCloudLibrary+pcl/test/bun0.pcd", Read(397, 397), ""),
    ("PointCloudLibrary+pcl/test/car6.pcd", Read(10031, 10031), ""),
    ("PointCloudLibrary+pcl/test/colored_cloud.pcd", Read(1000, 1000), ""),
    ("PointCloudLibrary+pcl/test/cturtle.pcd", Read(167198, 167198), ""),
    ("PointCloudLibrary+pcl/test/cube.ply", Read(24, 24), ""),
    ("PointCloudLibrary+pcl/test/curve2d.pcd", Read(51, 51), ""),
    ("PointCloudLibrary+pcl/test/curve3d.pcd", Read(110, 110), ""),
    ("PointCloudLibrary+pcl/test/five_people.pcd", Read(307200, 239075), "organised 640 × 480: 68125 NaN points dropped"),
    ("PointCloudLibrary+pcl/test/ism_test.pcd", Read(3400, 3400), ""),
    ("PointCloudLibrary+pcl/test/lamppost.pcd", Read(1771, 1771), ""),
    ("PointCloudLibrary+pcl/test/milk.pcd", Read(13704, 13704), ""),
    ("PointCloudLibrary+pcl/test/nhood_test.pcd", Read(36, 36), ""),
    ("PointCloudLibrary+pcl/test/octants.pcd", Read(8, 8), ""),
    ("PointCloudLibrary+pcl/test/office1.pcd", Read(307200, 254456), "organised 640 × 480: 52744 NaN points dropped"),
    ("PointCloudLibrary+pcl/test/pcl_logo.pcd", Read(12909, 12909), ""),
    ("PointCloudLibrary+pcl/test/rops_cloud.pcd", Read(32087, 32087), ""),
];

fn corpora() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/corpora")
}

/// The fields of one CSV line (double-quoted fields may hold commas).
fn csv_fields(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut quoted) = (Vec::new(), String::new(), false);
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '"' if quoted && chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    out.push(cur);
    out
}

/// Every regular file below `dir`, as paths relative to `root`.
fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            walk(root, &p, out);
        } else {
            out.push(p.strip_prefix(root).unwrap().to_string_lossy().replace('\\', "/"));
        }
    }
}

fn outcome(r: &asbuilt_core::Result<Loaded>) -> String {
    match r {
        Ok(l) => format!("Read({}, {})", l.records, l.cloud.len()),
        Err(e) => format!("Refused({e})"),
    }
}

fn matches(o: Outcome, r: &asbuilt_core::Result<Loaded>) -> bool {
    match (o, r) {
        (Read(n, valid), Ok(l)) => l.records == n && l.cloud.len() == valid,
        (Refused(text), Err(e)) => e.to_string().contains(text),
        _ => false,
    }
}

#[test]
fn every_corpus_file_is_read_as_the_mature_reader_reads_it() {
    let root = corpora();
    let Ok(csv) = std::fs::read_to_string(root.join("counts.csv")) else {
        eprintln!("SKIPPED: no third-party corpora at {} (counts.csv missing)", root.display());
        return;
    };
    let mut lines = csv.lines();
    let head = csv_fields(lines.next().unwrap());
    let col = |name: &str| head.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"));
    let (c_file, c_reader, c_points) = (col("file"), col("mature_reader"), col("mature_points"));
    let mut rows: BTreeMap<String, (String, String)> = BTreeMap::new();
    for l in lines.filter(|l| !l.trim().is_empty()) {
        let f = csv_fields(l);
        rows.insert(f[c_file].clone(), (f[c_reader].clone(), f[c_points].clone()));
    }
    let mut files = Vec::new();
    walk(&root, &root, &mut files);
    files.retain(|f| f != "README.md" && f != "counts.csv");

    let mut failures = Vec::new();
    for f in &files {
        if !rows.contains_key(f) {
            failures.push(format!("{f}: in the folder but not in counts.csv"));
        }
    }
    for f in rows.keys() {
        if !files.contains(f) {
            failures.push(format!("{f}: in counts.csv but not in the folder"));
        }
    }
    // Files read as the mature reader reads them, stated deviations, files without a mature reader.
    let (mut agree, mut deviate, mut ours) = (0, 0, 0);
    for f in files.iter().filter(|f| rows.contains_key(*f)) {
        let (reader, mature) = &rows[f];
        let path = root.join(f);
        let r = std::panic::catch_unwind(|| read_cloud(&path, &ReadParams::default()));
        let Ok(r) = r else {
            failures.push(format!("{f}: the reader panicked"));
            continue;
        };
        let got = outcome(&r);
        let deviation = DEVIATIONS.iter().find(|d| d.0 == f);
        let stated = OURS.iter().find(|d| d.0 == f);
        if let Some((_, o, why)) = deviation {
            deviate += 1;
            if !matches(*o, &r) {
                failures.push(format!("{f}: deviation stated as {o:?} ({why}), got {got}"));
            }
        } else if reader.is_empty() {
            ours += 1;
            match stated {
                Some((_, o, _)) if matches(*o, &r) => {}
                Some((_, o, _)) => failures.push(format!("{f}: stated {o:?}, got {got}")),
                None => failures.push(format!("{f}: no mature reader and no stated outcome; got {got}")),
            }
        } else {
            let ok = match (mature.as_str(), &r) {
                ("error", Err(_)) => true,
                (n, Ok(l)) => n.parse::<usize>().ok() == Some(l.records),
                _ => false,
            };
            if ok {
                agree += 1;
            } else {
                failures.push(format!("{f}: {reader} gives {mature}, AsBuilt {got}"));
            }
        }
    }
    for d in DEVIATIONS.iter().map(|d| d.0).chain(OURS.iter().map(|d| d.0)) {
        if !rows.contains_key(d) {
            failures.push(format!("{d}: stated in the test but not in counts.csv"));
        }
    }
    eprintln!(
        "corpora: {} files; {agree} read as the mature reader reads them, {deviate} stated deviations, \
         {ours} without a mature reader (behaviour stated)",
        files.len()
    );
    assert!(failures.is_empty(), "{} of {} corpus files:\n{}", failures.len(), files.len(), failures.join("\n"));
}
