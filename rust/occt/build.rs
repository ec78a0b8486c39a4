//! Builds the C++ half of the bridge (`cpp/`) against the system OpenCASCADE, the same one
//! FreeCAD links (Debian 12: OCCT 7.6 in /usr/include/opencascade). A second OCCT in FreeCAD's
//! process would break it, so this never builds or downloads its own copy.
use std::path::{Path, PathBuf};

/// The OCCT toolkits the bridge uses (all shipped by Debian's libocct-*-dev packages).
const TOOLKITS: &[&str] = &[
    "TKernel", "TKMath", "TKG2d", "TKG3d", "TKGeomBase", "TKGeomAlgo", "TKBRep", "TKTopAlgo",
    "TKPrim", "TKBO", "TKBool", "TKFillet", "TKOffset", "TKShHealing", "TKMesh", "TKXSBase",
    "TKSTEP", "TKSTEPBase", "TKSTEPAttr", "TKSTEP209", "TKIGES",
];

/// Rust files holding a `#[cxx::bridge]`; every `cpp/*.cpp` is compiled with them.
const BRIDGES: &[&str] = &["src/ffi.rs", "src/modeling.rs"];

fn find_include_dir() -> Option<PathBuf> {
    let candidates = std::env::var_os("OCCT_INCLUDE_DIR")
        .map(PathBuf::from)
        .into_iter()
        .chain(["/usr/include/opencascade", "/usr/local/include/opencascade"].map(PathBuf::from));
    candidates.into_iter().find(|d| d.join("Standard_Failure.hxx").is_file())
}

fn find_lib_dir() -> Option<PathBuf> {
    let candidates = std::env::var_os("OCCT_LIB_DIR").map(PathBuf::from).into_iter().chain(
        ["/usr/lib/x86_64-linux-gnu", "/usr/lib/aarch64-linux-gnu", "/usr/lib", "/usr/local/lib"]
            .map(PathBuf::from),
    );
    candidates.into_iter().find(|d| d.join("libTKernel.so").exists())
}

fn main() {
    println!("cargo:rerun-if-env-changed=OCCT_INCLUDE_DIR");
    println!("cargo:rerun-if-env-changed=OCCT_LIB_DIR");
    let (Some(include), Some(lib)) = (find_include_dir(), find_lib_dir()) else {
        panic!(
            "\n\nOpenCASCADE (OCCT) development files not found.\n\
             Install the OCCT that FreeCAD links, e.g. on Debian 12:\n    \
             sudo apt-get install libocct-foundation-dev libocct-modeling-data-dev \
             libocct-modeling-algorithms-dev libocct-data-exchange-dev\n\
             or set OCCT_INCLUDE_DIR and OCCT_LIB_DIR.\n"
        );
    };
    let cpp = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cpp");
    let mut build = cxx_build::bridges(BRIDGES);
    let mut sources: Vec<PathBuf> = std::fs::read_dir(&cpp)
        .expect("cpp/ folder next to the workspace root")
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "cpp"))
        .collect();
    sources.sort();
    build.files(&sources);
    build
        .include(&include)
        .include(&cpp)
        .std("c++17")
        .flag_if_supported("-Wno-deprecated-declarations")
        .flag_if_supported("-Wno-unused-parameter")
        .opt_level(2)
        .compile("asbuilt_occt_bridge");
    println!("cargo:rustc-link-search=native={}", lib.display());
    for tk in TOOLKITS {
        println!("cargo:rustc-link-lib=dylib={tk}");
    }
    for entry in std::fs::read_dir(&cpp).into_iter().flatten().flatten() {
        println!("cargo:rerun-if-changed={}", entry.path().display());
    }
    for rs in BRIDGES {
        println!("cargo:rerun-if-changed={rs}");
    }
}
