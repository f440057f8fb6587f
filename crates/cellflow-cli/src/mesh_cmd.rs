//! `cellflow mesh`: generate, inspect and convert membrane meshes.

use std::path::{Path, PathBuf};

use cellflow_core::membrane::energy::bending::JulicherBending;
use cellflow_core::membrane::generate::{ellipsoid, evans_fung_rbc, oblate_spheroid, sphere};
use cellflow_core::membrane::{geometry, EvansFung, MeshQuality, TriMesh};
use cellflow_core::Vec3;
use cellflow_io::mesh_format::{read_mesh, write_mesh, RawMesh};
use cellflow_io::vtk::{write_vtp, DataArray, TriangleMesh};
use clap::Subcommand;

/// Mesh subcommands.
#[derive(Subcommand)]
pub enum MeshCommand {
    /// Generate a closed mesh at any vertex count and write it (.off, .ply, .obj or .vtp).
    Generate {
        /// sphere | ellipsoid | platelet | rbc
        shape: String,
        /// Target number of vertices.
        #[arg(long, default_value_t = 1000)]
        vertices: usize,
        /// Sphere radius (µm).
        #[arg(long, default_value_t = 1.0)]
        radius: f64,
        /// Ellipsoid semi-axes a,b,c (µm).
        #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
        axes: Vec<f64>,
        /// Platelet: major semi-axis (µm) and aspect ratio S₂/S₁.
        #[arg(long, default_value_t = 1.5)]
        major: f64,
        /// Platelet aspect ratio S₂/S₁.
        #[arg(long, default_value_t = 0.47)]
        aspect: f64,
        /// Output file.
        #[arg(long)]
        out: PathBuf,
        /// Replace an existing file.
        #[arg(long)]
        force: bool,
    },
    /// Validate a mesh file and print its quality, area, volume and reduced volume.
    Info {
        /// Mesh file (.off, .ply, .obj).
        file: PathBuf,
    },
    /// Convert between mesh formats (.off, .ply, .obj, .vtp), validating on the way.
    Convert {
        /// Input mesh.
        input: PathBuf,
        /// Output file.
        output: PathBuf,
        /// Replace an existing file.
        #[arg(long)]
        force: bool,
    },
}

/// Reads and validates a mesh file.
pub fn load(path: &Path) -> Result<TriMesh, String> {
    let raw = read_mesh(path).map_err(|e| e.to_string())?;
    let v = raw.vertices.iter().map(|p| Vec3::from(*p)).collect();
    TriMesh::new(v, raw.triangles).map_err(|e| format!("{}: {e}", path.display()))
}

fn save(mesh: &TriMesh, path: &Path, force: bool) -> Result<(), String> {
    if path.exists() && !force {
        return Err(format!(
            "{} exists; use --force to replace it",
            path.display()
        ));
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    if ext == "vtp" {
        let x = mesh.vertices();
        let pts: Vec<[f64; 3]> = x.iter().map(|p| p.to_array()).collect();
        let normals: Vec<[f64; 3]> = geometry::vertex_normals(mesh, x)
            .iter()
            .map(|n| n.to_array())
            .collect();
        let areas = geometry::vertex_areas_mixed_voronoi(mesh, x);
        let valence: Vec<f64> = (0..mesh.vertex_count())
            .map(|v| mesh.valence(v) as f64)
            .collect();
        // Discrete mean curvature (Jülicher: edge-length-weighted dihedral angles over the vertex area).
        let (curvature, _) = JulicherBending::new(mesh, 1.0, 0.0).mean_curvatures(x);
        write_vtp(
            path,
            &TriangleMesh {
                points: &pts,
                triangles: mesh.triangles(),
            },
            &[
                DataArray::vectors3("normal", &normals),
                DataArray::scalars("vertex_area", &areas),
                DataArray::scalars("valence", &valence),
                DataArray::scalars("mean_curvature", &curvature),
            ],
            &[],
        )
        .map_err(|e| e.to_string())
    } else {
        let raw = RawMesh {
            vertices: mesh.vertices().iter().map(|p| p.to_array()).collect(),
            triangles: mesh.triangles().to_vec(),
        };
        write_mesh(path, &raw).map_err(|e| e.to_string())
    }
}

/// Runs a mesh subcommand.
pub fn run(cmd: MeshCommand) -> Result<(), String> {
    match cmd {
        MeshCommand::Generate {
            shape,
            vertices,
            radius,
            axes,
            major,
            aspect,
            out,
            force,
        } => {
            let mesh = match shape.as_str() {
                "sphere" => sphere(vertices, radius),
                "ellipsoid" => {
                    if axes.len() != 3 {
                        return Err("--axes needs three values a,b,c".into());
                    }
                    ellipsoid(vertices, axes[0], axes[1], axes[2])
                }
                "platelet" => oblate_spheroid(vertices, major, aspect),
                "rbc" => evans_fung_rbc(vertices, EvansFung::default()),
                other => {
                    return Err(format!(
                        "unknown shape '{other}' (sphere, ellipsoid, platelet, rbc)"
                    ))
                }
            }
            .map_err(|e| e.to_string())?;
            save(&mesh, &out, force)?;
            println!("{}", MeshQuality::of(&mesh).to_string().trim_end());
            println!("wrote {}", out.display());
            Ok(())
        }
        MeshCommand::Info { file } => {
            let mesh = load(&file)?;
            println!("{}", MeshQuality::of(&mesh).to_string().trim_end());
            Ok(())
        }
        MeshCommand::Convert {
            input,
            output,
            force,
        } => {
            let mesh = load(&input)?;
            save(&mesh, &output, force)?;
            println!(
                "wrote {} ({} vertices, {} triangles)",
                output.display(),
                mesh.vertex_count(),
                mesh.triangle_count()
            );
            Ok(())
        }
    }
}
