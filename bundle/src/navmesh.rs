//! `navmesh.obj`: the walkable surface as triangles in the Habitat world frame (+Y up). Habitat's
//! `build_navmesh_vertices/indices` export an unshared triangle soup; the reader welds vertices
//! with bit-identical positions so every triangle refers to shared vertices.

use std::collections::HashMap;
use std::io::Write;
use std::path::Path;

use crate::error::{BundleError, ReasonCode};

/// A welded triangle mesh. Vertex order is first appearance in the file, so it is deterministic.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NavMesh {
    pub vertices: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
}

impl NavMesh {
    /// Welds a soup: vertices with bit-identical coordinates become one; triangles with a
    /// repeated vertex (zero area by construction) are dropped.
    pub fn from_soup(positions: &[[f32; 3]], indices: &[[u32; 3]]) -> Self {
        let mut map: HashMap<[u32; 3], u32> = HashMap::new();
        let mut vertices = Vec::new();
        let mut remap = Vec::with_capacity(positions.len());
        for p in positions {
            let key = p.map(|c| if c == 0.0 { 0.0f32.to_bits() } else { c.to_bits() });
            let id = *map.entry(key).or_insert_with(|| {
                vertices.push(*p);
                (vertices.len() - 1) as u32
            });
            remap.push(id);
        }
        let triangles =
            indices.iter().map(|t| t.map(|i| remap[i as usize])).filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2]).collect();
        Self { vertices, triangles }
    }

    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// Writes the mesh as OBJ text (`v` lines, then 1-based `f` lines), as an unshared soup when
    /// `soup` is true (what Habitat exports), else with shared vertices.
    pub fn write_obj(&self, w: &mut impl Write, soup: bool) -> std::io::Result<()> {
        writeln!(w, "# cofls navmesh: Habitat world frame, +Y up, metres")?;
        if soup {
            for t in &self.triangles {
                for &i in t {
                    let v = self.vertices[i as usize];
                    writeln!(w, "v {} {} {}", v[0], v[1], v[2])?;
                }
            }
            for k in 0..self.triangles.len() {
                writeln!(w, "f {} {} {}", 3 * k + 1, 3 * k + 2, 3 * k + 3)?;
            }
        } else {
            for v in &self.vertices {
                writeln!(w, "v {} {} {}", v[0], v[1], v[2])?;
            }
            for t in &self.triangles {
                writeln!(w, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1)?;
            }
        }
        Ok(())
    }
}

/// Reads and welds a navmesh OBJ. An unreadable file and a file without triangles are errors
/// with distinct reasons; non-finite coordinates are unreadable.
pub fn read_navmesh(path: &Path) -> Result<NavMesh, BundleError> {
    let bytes =
        std::fs::read(path).map_err(|e| BundleError::new(ReasonCode::NavmeshUnreadable, format!("cannot read navmesh ({e})"), path))?;
    parse_navmesh(&bytes).map_err(|(reason, msg)| BundleError::new(reason, msg, path))
}

pub fn parse_navmesh(bytes: &[u8]) -> Result<NavMesh, (ReasonCode, String)> {
    let opts = tobj::LoadOptions { triangulate: true, single_index: true, ..Default::default() };
    let mut reader = std::io::BufReader::new(bytes);
    let (models, _) = tobj::load_obj_buf(&mut reader, &opts, |_| Err(tobj::LoadError::GenericFailure))
        .map_err(|e| (ReasonCode::NavmeshUnreadable, format!("not a valid OBJ file ({e})")))?;
    let mut positions = Vec::new();
    let mut indices = Vec::new();
    for model in &models {
        let mesh = &model.mesh;
        let base = positions.len() as u32;
        for p in mesh.positions.chunks_exact(3) {
            let v = [p[0], p[1], p[2]];
            if v.iter().any(|c| !c.is_finite()) {
                return Err((ReasonCode::NavmeshUnreadable, "navmesh has a non-finite vertex".into()));
            }
            positions.push(v);
        }
        for t in mesh.indices.chunks_exact(3) {
            let tri = [base + t[0], base + t[1], base + t[2]];
            if tri.iter().any(|&i| i as usize >= positions.len()) {
                return Err((ReasonCode::NavmeshUnreadable, "navmesh face refers to a missing vertex".into()));
            }
            indices.push(tri);
        }
    }
    let mesh = NavMesh::from_soup(&positions, &indices);
    if mesh.is_empty() {
        return Err((ReasonCode::NavmeshEmpty, "navmesh has no triangles".into()));
    }
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> NavMesh {
        NavMesh {
            vertices: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 1.0], [0.0, 0.0, 1.0]],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
        }
    }

    #[test]
    fn soup_round_trip_welds_back_to_the_shared_mesh() {
        let mut obj = Vec::new();
        quad().write_obj(&mut obj, true).unwrap();
        let text = String::from_utf8(obj.clone()).unwrap();
        assert_eq!(text.lines().filter(|l| l.starts_with("v ")).count(), 6);
        let back = parse_navmesh(&obj).unwrap();
        assert_eq!(back, quad());
    }

    #[test]
    fn empty_and_garbage_navmeshes_are_distinct_errors() {
        assert_eq!(parse_navmesh(b"# nothing\n").unwrap_err().0, ReasonCode::NavmeshEmpty);
        assert_eq!(parse_navmesh(b"v 0 0 0\nv 1 0 0\nf 1 2 7\n").unwrap_err().0, ReasonCode::NavmeshUnreadable);
        assert_eq!(parse_navmesh(b"v 0 0 nan\nv 1 0 0\nv 0 0 1\nf 1 2 3\n").unwrap_err().0, ReasonCode::NavmeshUnreadable);
    }
}
