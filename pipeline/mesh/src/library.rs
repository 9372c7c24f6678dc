//! A mesh library: the set of objects a dataset is generated from.
//!
//! A library is the built-in procedural set, a folder of mesh files (searched recursively,
//! names are paths relative to the folder without extension), or a YCB download folder
//! (`<id>/google_16k/textured.obj`, named `<id>`). The order is fixed (sorted by name), so the
//! same folder gives the same mesh indices on every machine.

use crate::MeshError;
use crate::load::{LoadOptions, load_mesh_file};
use crate::{Mesh, procedural};
use std::path::{Path, PathBuf};

/// Where a library's meshes come from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MeshSet {
    /// The built-in procedural shapes ([`procedural::builtin_set`]).
    Builtin,
    /// A folder of OBJ/STL/PLY files or a YCB download folder.
    Folder(PathBuf),
}

impl MeshSet {
    /// `"builtin"` is the procedural set; anything else is a folder path.
    pub fn parse(s: &str) -> Self {
        if s == "builtin" { Self::Builtin } else { Self::Folder(s.into()) }
    }
}

/// An ordered set of validated meshes with unique names.
#[derive(Debug, Clone)]
pub struct MeshLibrary {
    /// The meshes, sorted by name.
    pub meshes: Vec<Mesh>,
}

/// A mesh file found in a folder, before loading.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MeshEntry {
    /// The dataset name.
    pub name: String,
    /// The file.
    pub path: PathBuf,
}

impl MeshLibrary {
    /// Loads a library. `exclude` drops meshes by name or by id prefix (`"012"` drops
    /// `012_strawberry`), of the whole name or its [`base_name`]. Errors name the offending
    /// file.
    pub fn load(set: &MeshSet, opts: LoadOptions, exclude: &[String]) -> Result<Self, MeshError> {
        let mut meshes = match set {
            MeshSet::Builtin => procedural::builtin_set(),
            MeshSet::Folder(dir) => {
                let entries = scan_folder(dir)?;
                let kept: Vec<_> =
                    entries.into_iter().filter(|e| !excluded(&e.name, exclude)).collect();
                let mut out = Vec::with_capacity(kept.len());
                for e in kept {
                    out.push(load_mesh_file(&e.path, &e.name, opts)?);
                }
                out
            }
        };
        meshes.retain(|m| !excluded(&m.name, exclude));
        if meshes.is_empty() {
            let path = match set {
                MeshSet::Builtin => PathBuf::from("builtin"),
                MeshSet::Folder(d) => d.clone(),
            };
            return Err(MeshError::EmptyLibrary { path });
        }
        meshes.sort_by(|a, b| a.name.cmp(&b.name));
        Ok(Self { meshes })
    }

    /// The mesh with this name.
    pub fn get(&self, name: &str) -> Option<&Mesh> {
        self.meshes.iter().find(|m| m.name == name)
    }
}

/// The last part of a mesh name: `procedural/box_60x60x60` → `box_60x60x60`. A folder's
/// subfolders prefix its names, so everything that knows meshes by name (exclusions, the
/// benchmark's halves, the YCB list and masses, the scene levels' classes) reads this part:
/// `make meshes` writes `meshes/ycb/` and `meshes/procedural/`, and `MESHES=meshes` must
/// hold out and weigh the same objects as each folder alone.
pub fn base_name(name: &str) -> &str {
    name.rsplit('/').next().unwrap_or(name)
}

fn excluded(name: &str, exclude: &[String]) -> bool {
    let matches =
        |n: &str, x: &str| n == x || n.strip_prefix(x).is_some_and(|r| r.starts_with('_'));
    exclude.iter().any(|x| matches(name, x) || matches(base_name(name), x))
}

/// Lists the mesh files of a folder with their dataset names, sorted by name.
///
/// Inside a `google_16k` folder only `textured.obj` is taken (a YCB archive also holds the
/// same geometry as `.ply`/`.stl`), named after the object folder above it.
pub fn scan_folder(dir: &Path) -> Result<Vec<MeshEntry>, MeshError> {
    if !dir.is_dir() {
        return Err(MeshError::MissingFolder { path: dir.into() });
    }
    let mut out = Vec::new();
    for entry in walkdir::WalkDir::new(dir).follow_links(true).sort_by_file_name() {
        let entry = entry.map_err(|e| {
            let path = e.path().unwrap_or(dir).to_path_buf();
            MeshError::Io { path, source: e.into() }
        })?;
        if !entry.file_type().is_file() {
            continue;
        }
        let path = entry.path();
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
        if !matches!(ext.as_str(), "obj" | "stl" | "ply") {
            continue;
        }
        let rel = path.strip_prefix(dir).unwrap_or(path);
        let parts: Vec<String> =
            rel.components().map(|c| c.as_os_str().to_string_lossy().into_owned()).collect();
        let n = parts.len();
        let name = if n >= 3 && parts[n - 2] == "google_16k" {
            if parts[n - 1] != "textured.obj" {
                continue;
            }
            parts[n - 3].clone()
        } else {
            let mut p = parts.join("/");
            p.truncate(p.len() - ext.len() - 1);
            p
        };
        out.push(MeshEntry { name, path: path.to_path_buf() });
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    if let Some(w) = out.windows(2).find(|w| w[0].name == w[1].name) {
        return Err(MeshError::Parse {
            path: w[1].path.clone(),
            format: "mesh library",
            message: format!(
                "two files give the mesh name {:?} ({} and {}); rename one",
                w[0].name,
                w[0].path.display(),
                w[1].path.display()
            ),
        });
    }
    if out.is_empty() {
        return Err(MeshError::EmptyLibrary { path: dir.into() });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folder_names_and_ycb_layout() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path();
        let m = procedural::builtin("box_60x60x60").unwrap().to_obj();
        std::fs::create_dir_all(p.join("sub")).unwrap();
        std::fs::create_dir_all(p.join("003_cracker_box/google_16k")).unwrap();
        std::fs::write(p.join("a.obj"), &m).unwrap();
        std::fs::write(p.join("sub/b.OBJ"), &m).unwrap();
        std::fs::write(p.join("notes.txt"), "x").unwrap();
        std::fs::write(p.join("003_cracker_box/google_16k/textured.obj"), &m).unwrap();
        std::fs::write(p.join("003_cracker_box/google_16k/nontextured.ply"), "junk").unwrap();
        let names: Vec<_> = scan_folder(p).unwrap().into_iter().map(|e| e.name).collect();
        assert_eq!(names, ["003_cracker_box", "a", "sub/b"]);

        let lib =
            MeshLibrary::load(&MeshSet::Folder(p.into()), LoadOptions::default(), &["003".into()])
                .unwrap();
        assert_eq!(lib.meshes.iter().map(|m| m.name.as_str()).collect::<Vec<_>>(), ["a", "sub/b"]);
        // A subfolder's meshes are excluded by their own name too.
        let lib =
            MeshLibrary::load(&MeshSet::Folder(p.into()), LoadOptions::default(), &["b".into()])
                .unwrap();
        assert_eq!(
            lib.meshes.iter().map(|m| m.name.as_str()).collect::<Vec<_>>(),
            ["003_cracker_box", "a"]
        );
        assert_eq!(base_name("sub/b"), "b");
        assert_eq!(base_name("a"), "a");
    }

    #[test]
    fn duplicate_names_and_empty_or_missing_folders_are_refused() {
        let d = tempfile::tempdir().unwrap();
        let e = scan_folder(&d.path().join("nope")).unwrap_err();
        assert!(
            matches!(e, MeshError::MissingFolder { .. }) && e.to_string().contains("make meshes"),
            "{e}"
        );
        assert!(matches!(scan_folder(d.path()), Err(MeshError::EmptyLibrary { .. })));
        let m = procedural::builtin("box_60x60x60").unwrap().to_obj();
        std::fs::write(d.path().join("a.obj"), &m).unwrap();
        std::fs::write(d.path().join("a.ply"), "x").unwrap();
        let e = scan_folder(d.path()).unwrap_err();
        assert!(e.to_string().contains("two files give the mesh name \"a\""), "{e}");
    }

    #[test]
    fn a_bad_file_in_a_folder_names_the_file() {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join("bad.obj"), "v 0 0 0\nv 1 0 0\nf 1 2 3\n").unwrap();
        let e = MeshLibrary::load(&MeshSet::Folder(d.path().into()), LoadOptions::default(), &[])
            .unwrap_err();
        assert!(e.to_string().contains("bad.obj"), "{e}");
    }
}
