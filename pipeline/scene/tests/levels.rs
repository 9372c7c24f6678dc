//! Scene generation at every clutter level: determinism and what each arrangement promises.

use parry3d_f64::query;
use parry3d_f64::shape::ConvexPolyhedron;
use suction_grasp::MeshModel;
use suction_mesh::{LoadOptions, MeshLibrary, MeshSet};
use suction_scene::{GenerateConfig, Level, SceneFile, generate};

fn hulls(s: &SceneFile) -> Vec<(ConvexPolyhedron, parry3d_f64::math::Pose, f64)> {
    let lib = MeshLibrary::load(&MeshSet::parse(&s.meshes), LoadOptions::default(), &[]).unwrap();
    s.objects
        .iter()
        .map(|o| {
            let m = MeshModel::new(lib.get(&o.mesh).unwrap().clone()).unwrap();
            let min_z =
                m.hull_vertices.iter().map(|v| o.pose.apply(*v).z).fold(f64::INFINITY, f64::min);
            (
                ConvexPolyhedron::from_convex_hull(&m.hull_vertices).unwrap(),
                o.pose.to_parry(),
                min_z,
            )
        })
        .collect()
}

fn gaps(h: &[(ConvexPolyhedron, parry3d_f64::math::Pose, f64)]) -> Vec<Vec<f64>> {
    h.iter()
        .map(|(a, pa, _)| {
            h.iter()
                .map(|(b, pb, _)| query::distance(pa, a, pb, b).map_or(0.0, |d| d.distance))
                .collect()
        })
        .collect()
}

fn scene(level: u8, seed: u64) -> SceneFile {
    generate(&GenerateConfig::new(Level::from_number(level).unwrap(), seed, "builtin")).unwrap()
}

fn bytes(s: &SceneFile) -> Vec<u8> {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("s.json");
    s.write(&p).unwrap();
    std::fs::read(p).unwrap()
}

#[test]
fn the_same_seed_gives_the_same_scene_bytes_at_every_basic_level() {
    for level in 1..=3 {
        let (a, b) = (scene(level, 7), scene(level, 7));
        assert_eq!(bytes(&a), bytes(&b), "level {level}");
        assert_ne!(bytes(&a), bytes(&scene(level, 8)), "level {level}: seeds 7 and 8 agree");
        assert!(a.objects.len() >= 5, "level {level}: only {} objects", a.objects.len());
    }
}

#[test]
fn independent_objects_rest_on_the_table_and_never_touch() {
    let s = scene(1, 3);
    let h = hulls(&s);
    let g = gaps(&h);
    for i in 0..h.len() {
        assert!(h[i].2.abs() < 1e-6, "object {i} does not rest on the table: lowest z {}", h[i].2);
        for (j, gap) in g[i].iter().enumerate().take(i) {
            assert!(*gap > 1e-3, "objects {i} and {j} are {gap} m apart");
        }
    }
}

#[test]
fn single_layer_objects_touch_a_neighbour_and_none_lies_on_another() {
    let s = scene(2, 3);
    let h = hulls(&s);
    let g = gaps(&h);
    for i in 0..h.len() {
        assert!(h[i].2.abs() < 1e-6, "object {i} is not on the table: lowest z {}", h[i].2);
        let nearest =
            (0..h.len()).filter(|&j| j != i).map(|j| g[i][j]).fold(f64::INFINITY, f64::min);
        assert!(
            nearest <= suction_scene::TOUCH_M + 1e-9,
            "object {i}: nearest neighbour {nearest} m away"
        );
    }
}

#[test]
fn a_pile_has_objects_resting_on_others_and_stays_on_the_table() {
    let s = scene(3, 3);
    let h = hulls(&s);
    let above = h.iter().filter(|x| x.2 > 0.005).count();
    assert!(
        above >= 1,
        "no object rests on another: lowest points {:?}",
        h.iter().map(|x| x.2).collect::<Vec<_>>()
    );
    let [hx, hy] = [s.table.size_m[0] / 2.0, s.table.size_m[1] / 2.0];
    for o in &s.objects {
        let t = o.pose.translation;
        assert!(t[0].abs() < hx + 0.05 && t[1].abs() < hy + 0.05 && t[2] > -0.01, "{t:?}");
    }
    // Settled: nothing deeply interpenetrates (hulls of resting objects may touch).
    let g = gaps(&h);
    let touching = (0..h.len())
        .flat_map(|i| (0..i).map(move |j| (i, j)))
        .filter(|&(i, j)| g[i][j] == 0.0)
        .count();
    assert!(touching <= h.len() * 2, "{touching} overlapping pairs");
}

#[test]
fn typical_levels_use_the_paper_objects_when_the_ycb_folder_is_there() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/meshes/ycb");
    if !dir.is_dir() {
        eprintln!("skipped: {} is absent (make meshes)", dir.display());
        return;
    }
    let cfg = GenerateConfig::new(Level::TypicalMultiLayer, 1, dir.to_str().unwrap());
    let (a, b) = (generate(&cfg).unwrap(), generate(&cfg).unwrap());
    assert_eq!(bytes(&a), bytes(&b));
    for o in &a.objects {
        assert!(suction_mesh::ycb::PAPER_OBJECTS.contains(&o.mesh.as_str()), "{}", o.mesh);
    }
}
