//! Wavefront OBJ boundary surfaces through `tobj`: every object and group merged into one
//! triangle mesh (polygons triangulated as fans), materials ignored, points and lines skipped.
//! Faces keep the winding of the file (counter-clockwise seen from outside, by convention).

use std::path::Path;

use super::Source;
use crate::dataset::TriMesh;
use crate::{Error, Result};

/// Reads an OBJ file into one triangle mesh. A file with no faces is an error.
pub fn read_obj(path: &Path) -> Result<TriMesh> {
    obj_from(Source::File(path))
}

/// [`read_obj`] from bytes in memory; `name` stands for the path in messages.
pub fn read_obj_bytes(name: &Path, bytes: &[u8]) -> Result<TriMesh> {
    obj_from(Source::Memory { name, bytes })
}

fn obj_from(src: Source<'_>) -> Result<TriMesh> {
    let path = src.path();
    let mut reader = src.reader()?;
    let opts = tobj::LoadOptions {
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
        ..Default::default()
    };
    // Materials are irrelevant to a boundary: never open .mtl files.
    let (models, _) =
        tobj::load_obj_buf(&mut reader, &opts, |_| Err(tobj::LoadError::OpenFileFailed)).map_err(
            |e| Error::Parse {
                path: path.to_path_buf(),
                problem: format!("not a readable OBJ file: {e}"),
            },
        )?;
    let mut mesh = TriMesh::default();
    for model in &models {
        let m = &model.mesh;
        let base = mesh.vertices.len();
        let nv = m.positions.len() / 3;
        mesh.vertices
            .extend(m.positions.chunks_exact(3).map(|p| [p[0], p[1], p[2]]));
        for t in m.indices.chunks_exact(3) {
            let mut tri = [0u32; 3];
            for (slot, &i) in tri.iter_mut().zip(t) {
                if i as usize >= nv {
                    return Err(Error::Parse {
                        path: path.to_path_buf(),
                        problem: format!("a face uses vertex {i} of {nv}"),
                    });
                }
                *slot = u32::try_from(base + i as usize).map_err(|_| {
                    Error::BadInput(format!("{}: more than 2³² vertices", path.display()))
                })?;
            }
            mesh.triangles.push(tri);
        }
    }
    if mesh.triangles.is_empty() {
        return Err(Error::BadInput(format!("{}: no faces", path.display())));
    }
    if let Some(i) = mesh
        .vertices
        .iter()
        .position(|v| v.iter().any(|c| !c.is_finite()))
    {
        return Err(Error::BadInput(format!(
            "{}: vertex {i} is not finite ({:?})",
            path.display(),
            mesh.vertices[i]
        )));
    }
    Ok(mesh)
}
