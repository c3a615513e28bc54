//! The campaign table on disk: one CSV row per case, appended and flushed as
//! each case finishes, so that a killed campaign restarts where it stopped.
//! At restart a torn last line (the kill came mid-write) is cut off, the rows
//! already there are read back, and their ids are skipped.

use super::case::Row;
use std::collections::HashMap;
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;
use std::sync::Mutex;

/// The rows of `path` by id, after cutting a torn last line; an empty map if absent.
pub fn read_rows(path: &Path) -> Result<HashMap<String, Row>, String> {
    let err = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let Ok(mut f) = OpenOptions::new().read(true).write(true).open(path) else {
        return Ok(HashMap::new());
    };
    let mut bytes = Vec::new();
    f.read_to_end(&mut bytes).map_err(|e| err(&e))?;
    let keep = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    if keep < bytes.len() {
        f.set_len(keep as u64).map_err(|e| err(&e))?;
        f.seek(SeekFrom::Start(keep as u64)).map_err(|e| err(&e))?;
        bytes.truncate(keep);
    }
    parse(path, &bytes)
}

/// The complete rows of `path` by id, leaving the file alone (it may be being
/// written: a torn last line is skipped, not cut).
pub fn peek_rows(path: &Path) -> Result<HashMap<String, Row>, String> {
    let Ok(bytes) = std::fs::read(path) else {
        return Ok(HashMap::new());
    };
    let keep = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    parse(path, &bytes[..keep])
}

fn parse(path: &Path, bytes: &[u8]) -> Result<HashMap<String, Row>, String> {
    let err = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let mut rows = HashMap::new();
    let mut rd = csv::Reader::from_reader(bytes);
    for (n, r) in rd.deserialize::<Row>().enumerate() {
        let row = r.map_err(|e| err(&format!("row {}: {e}", n + 1)))?;
        if let Some(old) = rows.insert(row.id.clone(), row) {
            return Err(err(&format!("case {} appears twice", old.id)));
        }
    }
    Ok(rows)
}

/// Appends rows to the table, one flushed line per row (safe to share between threads).
pub struct Appender {
    w: Mutex<csv::Writer<File>>,
}

impl Appender {
    /// Open `path` for appending; writes the header if the file is new or empty.
    pub fn open(path: &Path) -> Result<Self, String> {
        let err = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
        let f = OpenOptions::new().create(true).append(true).open(path).map_err(|e| err(&e))?;
        let empty = f.metadata().map_err(|e| err(&e))?.len() == 0;
        let w = csv::WriterBuilder::new().has_headers(empty).from_writer(f);
        Ok(Self { w: Mutex::new(w) })
    }

    pub fn append(&self, row: &Row) -> Result<(), String> {
        let mut w = self.w.lock().map_err(|_| "table writer poisoned by a panic".to_string())?;
        w.serialize(row).map_err(|e| e.to_string())?;
        w.flush().map_err(|e| e.to_string())
    }
}

/// Write `rows` (sorted by index) as a fresh table: the gathered table of shards.
pub fn write_all(path: &Path, rows: &[Row]) -> Result<(), String> {
    let mut w = csv::Writer::from_path(path).map_err(|e| format!("{}: {e}", path.display()))?;
    for r in rows {
        w.serialize(r).map_err(|e| e.to_string())?;
    }
    w.flush().map_err(|e| e.to_string())?;
    let _ = w.into_inner().map(|mut f| f.flush());
    Ok(())
}
