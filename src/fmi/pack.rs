//! Packing the FMUs (SPEC §4 `rftca pack`): each `.fmu` is a zip with the
//! model's `modelDescription.xml` and `binaries/linux64/<modelIdentifier>.so`.
//! Both models share one binary, which picks the model by GUID.

use super::ModelInfo;
use std::io::Write;
use std::path::{Path, PathBuf};
use zip::write::SimpleFileOptions;

/// Write `<dir>/<modelIdentifier>.fmu` for each model; returns the paths.
pub fn pack(models: &[&ModelInfo], binary: &Path, dir: &Path) -> Result<Vec<PathBuf>, String> {
    let so = std::fs::read(binary)
        .map_err(|e| format!("{}: {e} (build it with `cargo build --release -p rftca-fmu`)", binary.display()))?;
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut out = Vec::new();
    for info in models {
        let path = dir.join(format!("{}.fmu", info.identifier));
        let file = std::fs::File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut zip = zip::ZipWriter::new(file);
        let opts = SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
        let err = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
        zip.start_file("modelDescription.xml", opts).map_err(|e| err(&e))?;
        zip.write_all(info.xml.as_bytes()).map_err(|e| err(&e))?;
        zip.start_file(format!("binaries/linux64/{}.so", info.identifier), opts.unix_permissions(0o755))
            .map_err(|e| err(&e))?;
        zip.write_all(&so).map_err(|e| err(&e))?;
        zip.finish().map_err(|e| err(&e))?;
        out.push(path);
    }
    Ok(out)
}
