//! `.vtr` (VTK XML `RectilinearGrid`) writer for cell-centred grid fields.

use std::io::Write;
use std::path::Path;

use super::{write_atomically, AppendedFile, Block, DataArray, VtkError};

/// The node coordinates of a rectilinear grid: `x.len() - 1` cells along x, etc.
///
/// Each axis needs at least 2 finite, strictly increasing values (a 2-D field is written
/// as one cell thick in z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RectilinearGrid<'a> {
    /// Node (cell-face) x coordinates.
    pub x: &'a [f64],
    /// Node (cell-face) y coordinates.
    pub y: &'a [f64],
    /// Node (cell-face) z coordinates.
    pub z: &'a [f64],
}

impl RectilinearGrid<'_> {
    /// Number of cells along x, y and z.
    pub fn cells(&self) -> [usize; 3] {
        [
            self.x.len().saturating_sub(1),
            self.y.len().saturating_sub(1),
            self.z.len().saturating_sub(1),
        ]
    }

    fn validate(&self) -> Result<usize, VtkError> {
        for (axis, c) in [("x", self.x), ("y", self.y), ("z", self.z)] {
            if c.len() < 2 {
                return Err(VtkError::invalid(format!(
                    "{axis} has {} node coordinates; at least 2 (one cell) are needed",
                    c.len()
                )));
            }
            if let Some(i) = c.iter().position(|v| !v.is_finite()) {
                return Err(VtkError::invalid(format!(
                    "{axis}[{i}] = {} is not finite",
                    c[i]
                )));
            }
            if let Some(i) = c.windows(2).position(|w| w[1] <= w[0]) {
                return Err(VtkError::invalid(format!(
                    "{axis} coordinates must increase strictly, but {axis}[{}] = {:?} follows {axis}[{i}] = {:?}",
                    i + 1,
                    c[i + 1],
                    c[i]
                )));
            }
        }
        let [nx, ny, nz] = self.cells();
        nx.checked_mul(ny)
            .and_then(|n| n.checked_mul(nz))
            .ok_or_else(|| VtkError::invalid("the number of cells overflows usize"))
    }
}

/// Write a `.vtr` file atomically. See [`write_vtr_to`] for the content.
pub fn write_vtr(
    path: &Path,
    grid: &RectilinearGrid<'_>,
    cell_data: &[DataArray<'_>],
) -> Result<(), VtkError> {
    let file = build(grid, cell_data).map_err(|e| e.with_path(path))?;
    write_atomically(path, |w| file.finish(w)).map_err(|e| VtkError::from(e).with_path(path))
}

/// Write a `.vtr` document to `writer`: the grid's coordinates and `cell_data` arrays,
/// each with `components × nx·ny·nz` values, cell `(i, j, k)` at tuple
/// `i + nx * (j + ny * k)`.
///
/// Fails with [`VtkError::Invalid`] before writing anything when the coordinates are not
/// strictly increasing and finite, an array has the wrong length or zero components, or
/// names are empty, duplicated or contain control characters.
pub fn write_vtr_to(
    mut writer: impl Write,
    grid: &RectilinearGrid<'_>,
    cell_data: &[DataArray<'_>],
) -> Result<(), VtkError> {
    let file = build(grid, cell_data)?;
    file.finish(&mut writer)?;
    Ok(())
}

fn build<'a>(
    grid: &RectilinearGrid<'a>,
    cell_data: &[DataArray<'a>],
) -> Result<AppendedFile<'a>, VtkError> {
    let cells = grid.validate()?;
    let [nx, ny, nz] = grid.cells();
    let extent = format!("0 {nx} 0 {ny} 0 {nz}");
    let mut f = AppendedFile::new("RectilinearGrid");
    f.line(&format!("  <RectilinearGrid WholeExtent=\"{extent}\">"));
    f.line(&format!("    <Piece Extent=\"{extent}\">"));
    f.line("      <PointData>");
    f.line("      </PointData>");
    f.data_section("CellData", "cell data", cell_data, cells)?;
    f.line("      <Coordinates>");
    f.array("        ", "Float64", Some("x"), 1, Block::F64(grid.x));
    f.array("        ", "Float64", Some("y"), 1, Block::F64(grid.y));
    f.array("        ", "Float64", Some("z"), 1, Block::F64(grid.z));
    f.line("      </Coordinates>");
    f.line("    </Piece>");
    f.line("  </RectilinearGrid>");
    Ok(f)
}
