//! Where a scene's masses come from: the user's table first, then YCB's published masses,
//! then the volume × the class density.

use std::path::Path;
use suction_scene::masses::{HOLLOW_DENSITY, SOLID_DENSITY};
use suction_scene::{GenerateConfig, Level, MassSource, Masses, generate, volume};

#[test]
fn masses_come_from_the_table_the_override_and_the_density_in_that_order() {
    let mut cfg = GenerateConfig::new(Level::BasicIndependent, 4, "builtin");
    cfg.objects = [8, 8];
    let plain = generate(&cfg).unwrap();
    let given = plain.objects[0].mesh.clone();
    cfg.masses = Masses([(given.clone(), 1.25)].into_iter().collect());
    let scene = generate(&cfg).unwrap();
    // The masses do not move the objects of an independent level.
    assert_eq!(
        plain.objects.iter().map(|o| (&o.mesh, o.pose)).collect::<Vec<_>>(),
        scene.objects.iter().map(|o| (&o.mesh, o.pose)).collect::<Vec<_>>()
    );
    let lib = scene.load(None).unwrap();
    for (o, placed) in scene.objects.iter().zip(&lib.objects) {
        assert!(!o.sha256.is_empty(), "{}: the scene records the mesh hash", o.mesh);
        if o.mesh == given {
            assert_eq!((o.mass_kg, o.mass_source), (1.25, Some(MassSource::Given)));
        } else {
            assert_eq!(o.mass_source, Some(MassSource::Density { kg_m3: SOLID_DENSITY }));
            let expected = volume(&placed.model) * SOLID_DENSITY;
            assert!((o.mass_kg - expected).abs() < 1e-12, "{}: {}", o.mesh, o.mass_kg);
        }
    }
}

#[test]
fn typical_scenes_weigh_the_published_masses_unless_told_otherwise() {
    let ycb = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/meshes/ycb");
    if !ycb.is_dir() {
        eprintln!("skipped: {} is absent (make meshes)", ycb.display());
        return;
    }
    let ycb = ycb.display().to_string();
    let mut drawn = std::collections::BTreeMap::new();
    for seed in 1..4 {
        let scene = generate(&GenerateConfig::new(Level::TypicalIndependent, seed, &ycb)).unwrap();
        for o in scene.objects {
            assert_eq!(o.mass_source, Some(MassSource::Published), "{}", o.mesh);
            drawn.insert(o.mesh, o.mass_kg);
        }
    }
    assert!(drawn.len() >= 5, "{drawn:?}");
    for (mesh, kg) in &drawn {
        assert_eq!(Some(*kg), suction_scene::masses::published_kg(mesh));
    }
    // A user's table overrides the published mass.
    let (mesh, _) = drawn.iter().next().unwrap();
    let mut cfg = GenerateConfig::new(Level::TypicalIndependent, 1, &ycb);
    cfg.masses = Masses([(mesh.clone(), 2.0)].into_iter().collect());
    let scene = generate(&cfg).unwrap();
    for o in scene.objects.iter().filter(|o| &o.mesh == mesh) {
        assert_eq!((o.mass_kg, o.mass_source), (2.0, Some(MassSource::Given)));
    }
}

#[test]
fn a_ycb_object_in_a_subfolder_still_weighs_its_published_mass() {
    // `MESHES=meshes` after `make meshes` names flat YCB files `ycb/<id>`.
    let ycb = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/meshes/ycb");
    let file = ycb.join("004_sugar_box.obj");
    if !file.is_file() {
        eprintln!("skipped: {} is absent (make meshes)", file.display());
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("ycb")).unwrap();
    std::fs::copy(&file, dir.path().join("ycb/004_sugar_box.obj")).unwrap();
    let folder = dir.path().display().to_string();
    let mut cfg = GenerateConfig::new(Level::TypicalIndependent, 3, &folder);
    cfg.objects = [2, 2];
    let scene = generate(&cfg).unwrap();
    for o in &scene.objects {
        assert_eq!(o.mesh, "ycb/004_sugar_box");
        assert_eq!(o.mass_source, Some(MassSource::Published));
        assert_eq!(Some(o.mass_kg), suction_scene::masses::published_kg("004_sugar_box"));
    }
}

#[test]
fn a_users_mesh_without_a_mass_weighs_its_volume_at_the_household_density() {
    let dir = tempfile::tempdir().unwrap();
    let cube = suction_mesh::procedural::cuboid(suction_mesh::Point::new(0.03, 0.02, 0.01), 2)
        .into_mesh("part");
    std::fs::write(dir.path().join("part.obj"), cube.to_obj()).unwrap();
    let folder = dir.path().display().to_string();
    let mut cfg = GenerateConfig::new(Level::TypicalIndependent, 2, &folder);
    cfg.objects = [2, 2];
    let scene = generate(&cfg).unwrap();
    assert_eq!(scene.objects.len(), 2);
    for o in &scene.objects {
        assert_eq!(o.mass_source, Some(MassSource::Density { kg_m3: HOLLOW_DENSITY }));
        // 60 × 40 × 20 mm.
        assert!((o.mass_kg - 48e-6 * HOLLOW_DENSITY).abs() < 1e-9, "{}", o.mass_kg);
    }
}

#[test]
fn a_mass_table_reads_as_json_or_toml_and_names_a_bad_entry() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("m.json");
    std::fs::write(&json, r#"{"box_60x60x60": 0.3, "my_part": 1.5}"#).unwrap();
    let toml = dir.path().join("m.toml");
    std::fs::write(&toml, "box_60x60x60 = 0.3\nmy_part = 1.5\n").unwrap();
    let a = Masses::read(&json).unwrap();
    assert_eq!(a, Masses::read(&toml).unwrap());
    assert_eq!(a.0.get("my_part"), Some(&1.5));
    std::fs::write(&toml, "box_60x60x60 = -1.0\n").unwrap();
    let e = Masses::read(&toml).unwrap_err().to_string();
    assert!(e.contains("m.toml") && e.contains("box_60x60x60"), "{e}");
    std::fs::write(&json, "[1, 2]").unwrap();
    let e = Masses::read(&json).unwrap_err().to_string();
    assert!(e.contains("m.json") && e.contains("JSON"), "{e}");
}
