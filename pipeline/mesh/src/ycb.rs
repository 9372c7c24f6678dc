//! Downloading and unpacking the official YCB `google_16k` meshes.
//!
//! The YCB Object and Model Set (Calli et al., CC BY 4.0) publishes one archive per object at
//! [`YCB_BASE_URL`]`/google/<id>_google_16k.tgz`, holding `<id>/google_16k/textured.obj` and
//! the same geometry in other formats. [`download`] fetches the archives it lacks and unpacks
//! each into the destination atomically (a temporary folder renamed into place), so an
//! interrupted download never leaves a half-written object behind.

use crate::MeshError;
use std::io::Read;
use std::path::{Path, PathBuf};

/// The official YCB data location (the address the YCB project's own scripts use).
pub const YCB_BASE_URL: &str = "http://ycb-benchmarks.s3-website-us-east-1.amazonaws.com/data";

/// The paper-like object list: 30 rigid objects a suction cup can seal on (every object of
/// the staged YCB set except 012 strawberry, 022 windex bottle, 056 tennis ball and 061 foam
/// brick, which are poor suction targets or broken scans).
pub const PAPER_OBJECTS: [&str; 30] = [
    "002_master_chef_can",
    "003_cracker_box",
    "004_sugar_box",
    "005_tomato_soup_can",
    "006_mustard_bottle",
    "007_tuna_fish_can",
    "008_pudding_box",
    "009_gelatin_box",
    "010_potted_meat_can",
    "011_banana",
    "013_apple",
    "014_lemon",
    "015_peach",
    "016_pear",
    "017_orange",
    "018_plum",
    "019_pitcher_base",
    "021_bleach_cleanser",
    "024_bowl",
    "025_mug",
    "029_plate",
    "035_power_drill",
    "036_wood_block",
    "053_mini_soccer_ball",
    "054_softball",
    "055_baseball",
    "057_racquetball",
    "062_dice",
    "065-a_cups",
    "077_rubiks_cube",
];

/// Whether the mesh called `name` is one of [`PAPER_OBJECTS`], by its
/// [`base_name`](crate::library::base_name) (`ycb/004_sugar_box` is).
pub fn is_paper_object(name: &str) -> bool {
    PAPER_OBJECTS.contains(&crate::library::base_name(name))
}

/// The objects left out of the paper-like list (and why), for configs that exclude them.
pub const PAPER_EXCLUDED: [&str; 4] = ["012", "022", "056", "061"];

/// The archive URL of one object.
pub fn archive_url(base: &str, id: &str) -> String {
    format!("{base}/google/{id}_google_16k.tgz")
}

/// Where an object's mesh lands under `dest`.
pub fn mesh_path(dest: &Path, id: &str) -> PathBuf {
    dest.join(id).join("google_16k").join("textured.obj")
}

/// Downloads every object in `ids` that `dest` lacks. Calls `progress(id, done)` after each.
pub fn download(
    base: &str,
    ids: &[&str],
    dest: &Path,
    mut progress: impl FnMut(&str, bool),
) -> Result<(), MeshError> {
    std::fs::create_dir_all(dest).map_err(|source| MeshError::Io { path: dest.into(), source })?;
    for id in ids {
        if mesh_path(dest, id).is_file() {
            progress(id, false);
            continue;
        }
        let url = archive_url(base, id);
        let dl = |message: String| MeshError::Download { what: url.clone(), message };
        let mut body = Vec::new();
        ureq::get(&url)
            .call()
            .map_err(|e| dl(e.to_string()))?
            .body_mut()
            .as_reader()
            .read_to_end(&mut body)
            .map_err(|e| dl(e.to_string()))?;
        unpack_archive(&body, id, dest)?;
        progress(id, true);
    }
    Ok(())
}

/// Unpacks one `<id>_google_16k.tgz` archive (its bytes) into `dest/<id>/`.
///
/// The archive must contain `<id>/google_16k/textured.obj`; entries outside `<id>/` are
/// refused. The object folder appears only once fully unpacked.
pub fn unpack_archive(tgz: &[u8], id: &str, dest: &Path) -> Result<(), MeshError> {
    let what = format!("{id}_google_16k.tgz");
    let bad = |message: String| MeshError::Download { what: what.clone(), message };
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| MeshError::Io { path, source }
    };
    let tmp = dest.join(format!(".partial-{id}"));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
    }
    std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;
    let mut archive = tar::Archive::new(flate2::read::GzDecoder::new(tgz));
    for entry in archive.entries().map_err(|e| bad(e.to_string()))? {
        let mut entry = entry.map_err(|e| bad(e.to_string()))?;
        let path = entry.path().map_err(|e| bad(e.to_string()))?.into_owned();
        if path.components().next().map(|c| c.as_os_str()) != Some(id.as_ref()) {
            return Err(bad(format!("unexpected entry {} outside {id}/", path.display())));
        }
        // `unpack_in` refuses `..` and absolute paths.
        let ok = entry.unpack_in(&tmp).map_err(|e| bad(e.to_string()))?;
        if !ok {
            return Err(bad(format!("unsafe entry {}", path.display())));
        }
    }
    if !mesh_path(&tmp, id).is_file() {
        return Err(bad(format!("the archive has no {id}/google_16k/textured.obj")));
    }
    let final_dir = dest.join(id);
    if final_dir.exists() {
        std::fs::remove_dir_all(&final_dir).map_err(io(&final_dir))?;
    }
    std::fs::rename(tmp.join(id), &final_dir).map_err(io(&final_dir))?;
    std::fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{MeshLibrary, MeshSet, procedural};

    fn tiny_archive(id: &str, with_mesh: bool, extra: Option<&str>) -> Vec<u8> {
        let obj = procedural::builtin("box_60x60x60").unwrap().to_obj();
        let gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        let mut b = tar::Builder::new(gz);
        let mut add = |path: &str, data: &[u8]| {
            let mut h = tar::Header::new_gnu();
            h.set_size(data.len() as u64);
            h.set_mode(0o644);
            h.set_cksum();
            b.append_data(&mut h, path, data).unwrap();
        };
        if with_mesh {
            add(&format!("{id}/google_16k/textured.obj"), obj.as_bytes());
        }
        add(&format!("{id}/google_16k/kinbody.xml"), b"<KinBody/>");
        if let Some(p) = extra {
            add(p, b"x");
        }
        b.into_inner().unwrap().finish().unwrap()
    }

    #[test]
    fn unpacks_into_a_loadable_ycb_folder() {
        let d = tempfile::tempdir().unwrap();
        unpack_archive(&tiny_archive("036_wood_block", true, None), "036_wood_block", d.path())
            .unwrap();
        assert!(mesh_path(d.path(), "036_wood_block").is_file());
        assert!(!d.path().join(".partial-036_wood_block").exists());
        let lib =
            MeshLibrary::load(&MeshSet::Folder(d.path().into()), Default::default(), &[]).unwrap();
        assert_eq!(lib.meshes[0].name, "036_wood_block");
    }

    #[test]
    fn refuses_archives_without_the_mesh_or_with_stray_entries() {
        let d = tempfile::tempdir().unwrap();
        let e = unpack_archive(&tiny_archive("x", false, None), "x", d.path()).unwrap_err();
        assert!(e.to_string().contains("no x/google_16k/textured.obj"), "{e}");
        assert!(!d.path().join("x").exists());
        let e = unpack_archive(&tiny_archive("x", true, Some("other/file")), "x", d.path())
            .unwrap_err();
        assert!(e.to_string().contains("outside x/"), "{e}");
        let e = unpack_archive(b"not gzip", "x", d.path()).unwrap_err();
        assert!(e.to_string().contains("x_google_16k.tgz"), "{e}");
    }

    #[test]
    fn the_paper_list_is_the_shared_set_minus_four() {
        assert_eq!(PAPER_OBJECTS.len(), 30);
        for x in PAPER_EXCLUDED {
            assert!(PAPER_OBJECTS.iter().all(|o| !o.starts_with(x)));
        }
        assert_eq!(
            archive_url(YCB_BASE_URL, "011_banana"),
            "http://ycb-benchmarks.s3-website-us-east-1.amazonaws.com/data/google/011_banana_google_16k.tgz"
        );
    }
}
