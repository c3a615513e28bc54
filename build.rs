//! Build script: links clarabel's BLAS/LAPACK statically (SPEC §5) so that the
//! binaries, and the FMU shared object above all, need no run-time BLAS.
use std::path::PathBuf;
use std::process::Command;

fn gcc_file(name: &str) -> Option<PathBuf> {
    let out = Command::new("cc").arg(format!("-print-file-name={name}")).output().ok()?;
    let p = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
    p.is_absolute().then_some(p)
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    let openblas_dirs = ["/usr/lib/x86_64-linux-gnu/openblas-pthread", "/usr/lib/aarch64-linux-gnu/openblas-pthread"];
    let dir = openblas_dirs
        .iter()
        .find(|d| PathBuf::from(d).join("libopenblas.a").exists())
        .expect("libopenblas.a not found: install Debian's libopenblas-dev (scripts/setup does)");
    println!("cargo:rustc-link-search=native={dir}");
    for lib in ["libgfortran.a", "libquadmath.a"] {
        let p = gcc_file(lib).unwrap_or_else(|| panic!("{lib} not found: install libgfortran-12-dev"));
        println!("cargo:rustc-link-search=native={}", p.parent().unwrap().display());
    }
    println!("cargo:rustc-link-lib=static:-bundle=openblas");
    println!("cargo:rustc-link-lib=static:-bundle=gfortran");
    println!("cargo:rustc-link-lib=static:-bundle=quadmath");
}
