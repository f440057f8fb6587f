//! `.vtp` (VTK XML `PolyData`) writer for triangle meshes.

use std::io::Write;
use std::path::Path;

use super::{write_atomically, AppendedFile, Block, DataArray, VtkError};

/// A triangle mesh to write: vertex positions and 0-based triangles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriangleMesh<'a> {
    /// Vertex positions.
    pub points: &'a [[f64; 3]],
    /// Triangles, each index `< points.len()`.
    pub triangles: &'a [[u32; 3]],
}

/// Write a `.vtp` file atomically. See [`write_vtp_to`] for the content.
pub fn write_vtp(
    path: &Path,
    mesh: &TriangleMesh<'_>,
    point_data: &[DataArray<'_>],
    cell_data: &[DataArray<'_>],
) -> Result<(), VtkError> {
    let file = build(mesh, point_data, cell_data).map_err(|e| e.with_path(path))?;
    write_atomically(path, |w| file.finish(w)).map_err(|e| VtkError::from(e).with_path(path))
}

/// Write a `.vtp` document to `writer`: points (`Float64`, 3 components), triangles as
/// `Polys` (`Int64` `connectivity` and `offsets`), `point_data` arrays with one tuple per
/// point and `cell_data` arrays with one tuple per triangle (may be empty).
///
/// Fails with [`VtkError::Invalid`] before writing anything when a triangle index is out
/// of range, a point is not finite, an array has the wrong length or zero components, or
/// names are empty, duplicated or contain control characters.
pub fn write_vtp_to(
    mut writer: impl Write,
    mesh: &TriangleMesh<'_>,
    point_data: &[DataArray<'_>],
    cell_data: &[DataArray<'_>],
) -> Result<(), VtkError> {
    let file = build(mesh, point_data, cell_data)?;
    file.finish(&mut writer)?;
    Ok(())
}

fn build<'a>(
    mesh: &TriangleMesh<'a>,
    point_data: &[DataArray<'a>],
    cell_data: &[DataArray<'a>],
) -> Result<AppendedFile<'a>, VtkError> {
    let np = mesh.points.len();
    let nt = mesh.triangles.len();
    if let Some(i) = mesh
        .points
        .iter()
        .position(|p| p.iter().any(|c| !c.is_finite()))
    {
        return Err(VtkError::invalid(format!(
            "point {i} = {:?} is not finite",
            mesh.points[i]
        )));
    }
    for (t, tri) in mesh.triangles.iter().enumerate() {
        if let Some(&i) = tri.iter().find(|&&i| i as usize >= np) {
            return Err(VtkError::invalid(format!(
                "triangle {t} refers to point {i} but the mesh has {np} points"
            )));
        }
    }
    let mut f = AppendedFile::new("PolyData");
    f.line("  <PolyData>");
    f.line(&format!(
        "    <Piece NumberOfPoints=\"{np}\" NumberOfVerts=\"0\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"{nt}\">"
    ));
    f.data_section("PointData", "point data", point_data, np)?;
    f.data_section("CellData", "cell data", cell_data, nt)?;
    f.line("      <Points>");
    f.array(
        "        ",
        "Float64",
        Some("Points"),
        3,
        Block::F64(mesh.points.as_flattened()),
    );
    f.line("      </Points>");
    f.line("      <Polys>");
    f.array(
        "        ",
        "Int64",
        Some("connectivity"),
        1,
        Block::Connectivity(mesh.triangles),
    );
    f.array(
        "        ",
        "Int64",
        Some("offsets"),
        1,
        Block::TriangleOffsets(nt),
    );
    f.line("      </Polys>");
    f.line("    </Piece>");
    f.line("  </PolyData>");
    Ok(f)
}
