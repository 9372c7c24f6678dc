//! Cost of one kept example, split into ray casting, seal test, QP and patch rendering, and
//! examples per second on one core and on all cores.
//!
//! Run with `make bench` (or `cargo bench -p suction-grasp --bench metric`). Meshes: a YCB
//! mesh from `../shared/meshes/ycb` when present, and procedural ones. `BENCH_EXAMPLES`
//! sets the examples per row (default 3000).

#![allow(clippy::print_stdout, missing_docs)]

use rayon::prelude::*;
use std::time::{Duration, Instant};
use suction_grasp::scene::MeshModel;
use suction_grasp::{Generator, GeneratorConfig};
use suction_mesh::{LoadOptions, Mesh, MeshLibrary, MeshSet, procedural};

struct Row {
    name: String,
    tris: usize,
    candidates: f64,
    probes: f64,
    ray_us: f64,
    seal_us: f64,
    qp_us: f64,
    qps: f64,
    patch_us: f64,
    scene_us: f64,
    one_core: f64,
    all_cores: f64,
}

fn bench_mesh(mesh: Mesh, n: u64) -> Row {
    let name = mesh.name.clone();
    let tris = mesh.triangles.len();
    let g = Generator::new(
        vec![MeshModel::new(mesh).unwrap()],
        GeneratorConfig { seed: 1, ..Default::default() },
    )
    .unwrap();
    let per_pose = g.config().sampling.examples_per_pose as u64;

    // Profiled single-threaded pass.
    let (mut seal, mut qp, mut render, mut noise, mut scene_t) =
        (Duration::ZERO, Duration::ZERO, Duration::ZERO, Duration::ZERO, Duration::ZERO);
    let (mut probes, mut patch_probes, mut candidates, mut qps) = (0u64, 0u64, 0u64, 0u64);
    for group in 0..n.div_ceil(per_pose) {
        let t = Instant::now();
        let (mesh, scene) = g.scene(group);
        scene_t += t.elapsed();
        for i in group * per_pose..((group + 1) * per_pose).min(n) {
            let (e, p) = g.example_profiled(mesh, &scene, i).unwrap();
            seal += p.seal;
            qp += p.qp;
            render += p.render;
            noise += p.noise;
            probes += p.seal_probes + p.patch_probes;
            patch_probes += p.patch_probes;
            candidates += e.attempts as u64;
            qps += p.qps;
        }
    }
    // Cost of one probe: rendering the clean patch is 1,089 probes and a sum, so its time
    // per probe is the probe cost (a slight overestimate).
    let ns_probe = render.as_nanos() as f64 / patch_probes as f64;
    let seal_probes = probes - patch_probes;
    let us = |d: Duration| d.as_secs_f64() * 1e6 / n as f64;

    // Plain throughput, one thread and all threads.
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let t = Instant::now();
        let total: usize = pool.install(|| {
            (0..n.div_ceil(per_pose))
                .into_par_iter()
                .map(|grp| g.generate(grp * per_pose..((grp + 1) * per_pose).min(n)).unwrap().len())
                .sum()
        });
        total as f64 / t.elapsed().as_secs_f64()
    };
    let one_core = run(1);
    let all_cores = run(rayon::current_num_threads());
    Row {
        name,
        tris,
        candidates: candidates as f64 / n as f64,
        probes: probes as f64 / n as f64,
        ray_us: probes as f64 * ns_probe / 1e3 / n as f64,
        seal_us: us(seal) - seal_probes as f64 * ns_probe / 1e3 / n as f64,
        qp_us: us(qp),
        qps: qps as f64 / n as f64,
        patch_us: us(noise),
        scene_us: us(scene_t),
        one_core,
        all_cores,
    }
}

fn main() {
    let n: u64 = std::env::var("BENCH_EXAMPLES").ok().and_then(|s| s.parse().ok()).unwrap_or(3000);
    let mut meshes = Vec::new();
    let ycb = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/meshes/ycb");
    if ycb.is_dir() {
        let lib = MeshLibrary::load(&MeshSet::Folder(ycb), LoadOptions::default(), &[]).unwrap();
        for name in ["003_cracker_box", "011_banana", "025_mug"] {
            meshes.push(lib.get(name).unwrap().clone());
        }
    } else {
        eprintln!("note: {} not found; YCB rows skipped", ycb.display());
    }
    for name in ["box_120x80x30", "bumpy_sphere_r50", "dented_box_120x90x50"] {
        meshes.push(procedural::builtin(name).unwrap());
    }
    println!(
        "suction-grasp metric benchmark: {n} kept examples per mesh, {} threads for 'all cores'",
        rayon::current_num_threads()
    );
    println!(
        "times are per kept example (µs), columns do not overlap: ray casting = all probes (candidate centres,"
    );
    println!(
        "seal tests and the 11x11x3x3 patch rays) at the per-probe cost of the patch render; seal test = the checks"
    );
    println!(
        "without their probes; patch = the noise; scene = the per-pose grid build, shared by the pose's examples.\n"
    );
    println!(
        "| mesh | triangles | candidates | probes | ray casting | seal test | QP (solves) | patch | scene | ex/s 1 core | ex/s all cores |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for m in meshes {
        let r = bench_mesh(m, n);
        println!(
            "| {} | {} | {:.2} | {:.0} | {:.1} | {:.1} | {:.1} ({:.1}) | {:.1} | {:.1} | {:.0} | {:.0} |",
            r.name,
            r.tris,
            r.candidates,
            r.probes,
            r.ray_us,
            r.seal_us,
            r.qp_us,
            r.qps,
            r.patch_us,
            r.scene_us,
            r.one_core,
            r.all_cores
        );
    }
}
