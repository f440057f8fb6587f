//! `.pvd` time-series collection writer.

use std::io::Write;
use std::path::{Component, Path, PathBuf};

use super::{write_atomically, xml_attr, VtkError};

/// One dataset of a `.pvd` collection.
#[derive(Debug, Clone, PartialEq)]
pub struct PvdEntry {
    /// Simulation time (`timestep` attribute), finite.
    pub time: f64,
    /// Part number (`part` attribute): datasets with the same time and different parts
    /// are shown together (e.g. the fluid grid and each cell's membrane).
    pub part: u32,
    /// File name relative to the `.pvd` file's directory.
    pub file: String,
}

/// Writes a ParaView `.pvd` collection and keeps it valid at all times.
///
/// [`PvdWriter::create`] writes an empty collection; every [`add`](Self::add) appends an
/// entry and rewrites the whole (small) file atomically (temporary file + rename), so
/// a run that crashes leaves a readable series of every dataset registered so far.
/// Register a dataset *after* its own file has been written.
///
/// ```text
/// <VTKFile type="Collection" version="0.1" byte_order="LittleEndian">
///   <Collection>
///     <DataSet timestep="0.5" group="" part="0" file="fluid_000010.vtr"/>
///   </Collection>
/// </VTKFile>
/// ```
///
/// Times are written with shortest round-trip formatting; they are not required to
/// increase.
#[derive(Debug)]
pub struct PvdWriter {
    path: PathBuf,
    entries: Vec<PvdEntry>,
}

impl PvdWriter {
    /// Start a new collection at `path`, replacing any existing file, and write it
    /// (empty) at once.
    pub fn create(path: impl Into<PathBuf>) -> Result<Self, VtkError> {
        let w = PvdWriter {
            path: path.into(),
            entries: Vec::new(),
        };
        w.rewrite()?;
        Ok(w)
    }

    /// The `.pvd` file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The entries written so far.
    pub fn entries(&self) -> &[PvdEntry] {
        &self.entries
    }

    /// Append `(time, file)` as part 0 and rewrite the collection.
    pub fn add(&mut self, time: f64, file: &str) -> Result<(), VtkError> {
        self.add_part(time, 0, file)
    }

    /// Append `(time, part, file)` and rewrite the collection.
    ///
    /// `file` must be a non-empty relative path (so a run directory can be moved); `time`
    /// must be finite. On error the collection is unchanged.
    pub fn add_part(&mut self, time: f64, part: u32, file: &str) -> Result<(), VtkError> {
        let invalid = |what: String| VtkError::invalid(what).with_path(&self.path);
        if !time.is_finite() {
            return Err(invalid(format!("time {time} of {file:?} is not finite")));
        }
        let p = Path::new(file);
        if file.is_empty()
            || p.is_absolute()
            || p.components()
                .any(|c| matches!(c, Component::Prefix(_) | Component::RootDir))
        {
            return Err(invalid(format!(
                "dataset file {file:?} must be a non-empty path relative to the .pvd file"
            )));
        }
        xml_attr(file, "dataset file").map_err(|e| e.with_path(&self.path))?;
        self.entries.push(PvdEntry {
            time,
            part,
            file: file.to_string(),
        });
        if let Err(e) = self.rewrite() {
            self.entries.pop();
            return Err(e);
        }
        Ok(())
    }

    fn rewrite(&self) -> Result<(), VtkError> {
        let mut xml = String::from(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n  <Collection>\n",
        );
        for e in &self.entries {
            let file = xml_attr(&e.file, "dataset file").map_err(|e| e.with_path(&self.path))?;
            xml.push_str(&format!(
                "    <DataSet timestep=\"{:?}\" group=\"\" part=\"{}\" file=\"{file}\"/>\n",
                e.time, e.part
            ));
        }
        xml.push_str("  </Collection>\n</VTKFile>\n");
        write_atomically(&self.path, |w| w.write_all(xml.as_bytes()))
            .map_err(|e| VtkError::from(e).with_path(&self.path))
    }
}
