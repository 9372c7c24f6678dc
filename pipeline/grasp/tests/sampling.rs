//! Example sampling: determinism across batching and threads, recomputability from the
//! stored fields, and the sampling weights.

mod common;

use rayon::prelude::*;
use suction_grasp::grasp::evaluate;
use suction_grasp::patch::{add_noise, render_clean};
use suction_grasp::scene::{MeshModel, RaycastBackend, Scene};
use suction_grasp::{Generator, GeneratorConfig, GraspExample};
use suction_mesh::{LoadOptions, MeshLibrary, MeshSet, procedural};

fn generator(names: &[&str], seed: u64) -> Generator {
    let models = names.iter().map(|n| common::builtin(n)).collect();
    Generator::new(models, GeneratorConfig { seed, ..Default::default() }).unwrap()
}

fn key(e: &GraspExample) -> (u64, u64, Vec<u32>, u64) {
    (e.example_id, e.quality.to_bits(), e.patch.iter().map(|v| v.to_bits()).collect(), e.noise_seed)
}

#[test]
fn examples_do_not_depend_on_batching_or_threads() {
    let g = generator(&["box_120x80x30", "bumpy_sphere_r50", "cylinder_r35_h100"], 7);
    let whole: Vec<_> = g.generate(0..120).unwrap().iter().map(key).collect();
    let mut split = g.generate(0..37).unwrap();
    split.extend(g.generate(37..120).unwrap());
    assert_eq!(whole, split.iter().map(key).collect::<Vec<_>>());
    for threads in [1, 2, 3] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let par: Vec<_> = pool.install(|| {
            (0..120u64).into_par_iter().map(|i| g.generate(i..i + 1).unwrap().remove(0)).collect()
        });
        assert_eq!(whole, par.iter().map(key).collect::<Vec<_>>(), "{threads} threads");
    }
    // A different seed gives different examples.
    let other = generator(&["box_120x80x30", "bumpy_sphere_r50", "cylinder_r35_h100"], 8);
    assert_ne!(whole, other.generate(0..120).unwrap().iter().map(key).collect::<Vec<_>>());
}

#[test]
fn every_example_can_be_recomputed_from_its_fields() {
    let g = generator(&["dented_box_120x90x50", "capsule_r25_l120"], 11);
    let cfg = g.config().clone();
    for e in g.generate(0..60).unwrap() {
        let model = &g.models()[e.mesh_index as usize];
        assert_eq!(model.mesh.sha256, e.mesh_sha256);
        for backend in [RaycastBackend::Grid, RaycastBackend::Parry] {
            let scene = Scene::new(model, e.pose, backend);
            let ev = evaluate(&scene, e.center.xy(), e.radius, &cfg.metric).unwrap();
            assert!((ev.center.0[2] - e.center.0[2]).abs() < 1e-12);
            assert!(
                (ev.quality - e.quality).abs() < 1e-6,
                "{backend:?}: {} vs {}",
                ev.quality,
                e.quality
            );
            let clean = render_clean(&scene, e.center.xy(), e.center.0[2], e.radius.m(), 3);
            let patch = add_noise(&clean, e.noise_sigma, e.radius.mm(), e.noise_seed);
            let worst = patch.iter().zip(&e.patch).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            assert!(worst < 1e-4, "{backend:?}: patch differs by {worst}");
        }
    }
}

#[test]
fn labels_and_weights_follow_the_spec() {
    let g = generator(&["box_60x60x60", "sphere_r40", "cone_r50_h80", "bumpy_box_100x80x40"], 3);
    let examples = g.generate(0..300).unwrap();
    let (mut sealed, mut unsealed) = (0, 0);
    for e in &examples {
        let mean = e.quality_per_rotation.iter().sum::<f64>() / e.quality_per_rotation.len() as f64;
        assert!((mean - e.quality).abs() < 1e-12);
        assert!((0.0..=35.0).contains(&e.quality));
        assert!((10.0..=30.0).contains(&e.radius.mm()));
        assert!((0.01..=0.07).contains(&e.noise_sigma));
        assert!(e.patch.iter().all(|v| v.is_finite()));
        if e.sealed_fraction > 0.0 {
            sealed += 1;
            assert_eq!(e.weight, 1.0);
        } else {
            unsealed += 1;
            assert_eq!(e.quality, 35.0);
            assert!((e.weight - 10.0).abs() < 1e-12);
        }
    }
    assert!(sealed > 0 && unsealed > 0, "sealed {sealed}, unsealed {unsealed}");
}

#[test]
fn ycb_meshes_give_the_same_labels_with_both_backends() {
    let Some(dir) = common::ycb_dir() else { return };
    let lib = MeshLibrary::load(&MeshSet::Folder(dir), LoadOptions::default(), &[]).unwrap();
    assert_eq!(lib.meshes.len(), 34);
    let pick = ["003_cracker_box", "011_banana", "025_mug"];
    let models: Vec<MeshModel> =
        pick.iter().map(|n| MeshModel::new(lib.get(n).unwrap().clone()).unwrap()).collect();
    let cfg = GeneratorConfig { seed: 5, ..Default::default() };
    let grid = Generator::new(models, cfg.clone()).unwrap();
    let examples = grid.generate(0..48).unwrap();
    for e in &examples {
        let model = &grid.models()[e.mesh_index as usize];
        let scene = Scene::new(model, e.pose, RaycastBackend::Parry);
        let ev = evaluate(&scene, e.center.xy(), e.radius, &cfg.metric).unwrap();
        assert!(
            (ev.quality - e.quality).abs() < 1e-6,
            "{}: {} vs {}",
            e.mesh,
            ev.quality,
            e.quality
        );
    }
    assert!(examples.iter().any(|e| e.sealed_fraction > 0.0));
}

#[test]
fn a_mesh_smaller_than_the_cup_is_reported_not_looped_on() {
    let tiny = procedural::sphere(0.002, 16, 8).into_mesh("bead");
    let cfg = GeneratorConfig {
        sampling: suction_grasp::SamplingConfig {
            max_attempts: 500,
            unsealed_keep: 1e-9,
            ..Default::default()
        },
        ..Default::default()
    };
    let g = Generator::new(vec![MeshModel::new(tiny).unwrap()], cfg).unwrap();
    let e = g.generate(0..1).unwrap_err();
    assert!(e.to_string().contains("mesh bead"), "{e}");
}
