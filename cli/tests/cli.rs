//! The `suction` binary end to end: resume after `kill -9`, `verify` exit codes, refusal of a
//! mixed folder, the object halves of the picking benchmark, and the error messages users see.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn suction() -> Command {
    Command::new(env!("CARGO_BIN_EXE_suction"))
}

fn run(args: &[&str]) -> (bool, String) {
    let o = suction().args(args).output().unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).into_owned() + &String::from_utf8_lossy(&o.stdout),
    )
}

fn shard_bytes(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".parquet"))
        .map(|e| (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap()))
        .collect();
    v.sort();
    v
}

#[test]
fn resume_after_kill_9_gives_byte_identical_shards() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let args = |d: &Path| {
        vec![
            "generate".to_string(),
            "--preset".into(),
            "tiny".into(),
            "--examples".into(),
            "12000".into(),
            "--out".into(),
            d.display().to_string(),
        ]
    };
    // Kill the first run once some, but not all, shards are written.
    let mut child = suction()
        .args(args(a.path()))
        .env("RAYON_NUM_THREADS", "2")
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    loop {
        let done = std::fs::read_dir(a.path().join("_summaries"))
            .map(|d| {
                d.filter_map(|e| e.ok())
                    .filter(|e| e.file_name().to_string_lossy().ends_with(".json"))
                    .count()
            })
            .unwrap_or(0);
        if done >= 2 || t0.elapsed() > Duration::from_secs(120) {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(!a.path().join("_SUCCESS").exists(), "the run finished before it could be killed");
    let (ok, log) = run(&args(a.path()).iter().map(String::as_str).collect::<Vec<_>>());
    assert!(ok, "{log}");
    assert!(a.path().join("_SUCCESS").exists());
    // A clean run with one thread.
    let mut clean = args(b.path());
    clean.extend(["--threads".into(), "1".into()]);
    let (ok, log) = run(&clean.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(ok, "{log}");
    let (sa, sb) = (shard_bytes(a.path()), shard_bytes(b.path()));
    assert_eq!(sa.len(), 12);
    assert!(sa == sb, "shards differ after kill and resume");
    assert_eq!(
        std::fs::read(a.path().join("_manifest.json")).unwrap(),
        std::fs::read(b.path().join("_manifest.json")).unwrap()
    );
    // A second run does nothing and says so.
    let (ok, log) = run(&args(a.path()).iter().map(String::as_str).collect::<Vec<_>>());
    assert!(ok && log.contains("skipped"), "{log}");
}

#[test]
fn verify_exits_non_zero_naming_the_bad_shard() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().display().to_string();
    let (ok, log) = run(&["generate", "--preset", "tiny", "--examples", "2000", "--out", &out]);
    assert!(ok, "{log}");
    let (ok, log) = run(&["verify", "--out", &out]);
    assert!(ok, "{log}");
    let shard = d.path().join("part-00001-of-00002.parquet");
    let bytes = std::fs::read(&shard).unwrap();
    std::fs::write(&shard, &bytes[..bytes.len() / 2]).unwrap();
    let (ok, log) = run(&["verify", "--out", &out]);
    assert!(!ok);
    assert!(
        log.contains("part-00001-of-00002.parquet")
            && !log.contains("part-00000-of-00002.parquet:"),
        "{log}"
    );
}

#[test]
fn a_second_config_in_the_same_folder_is_refused_with_a_hint() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().display().to_string();
    assert!(run(&["generate", "--preset", "tiny", "--examples", "500", "--out", &out]).0);
    let (ok, log) = run(&["generate", "--preset", "tiny", "--examples", "900", "--out", &out]);
    assert!(!ok);
    assert!(
        log.contains("different config") && log.contains("examples = 900") && log.contains("hint:"),
        "{log}"
    );
}

/// The mesh names a finished dataset was made of (its manifest).
fn mesh_names(dir: &Path) -> Vec<String> {
    let (manifest, _) = suction_dataset::Manifest::read(dir).unwrap();
    manifest.meshes.into_iter().map(|m| m.name).collect()
}

#[test]
fn the_two_object_halves_are_disjoint_and_another_seed_gives_other_rows() {
    let d = tempfile::tempdir().unwrap();
    let dataset = |name: &str, extra: &[&str]| {
        let out = d.path().join(name);
        let mut args = vec!["generate", "--preset", "tiny", "--examples", "300", "--threads", "1"];
        args.extend_from_slice(extra);
        let out_s = out.display().to_string();
        args.extend_from_slice(&["--out", &out_s]);
        let (ok, log) = run(&args);
        assert!(ok, "{log}");
        out
    };
    let training = dataset("training", &["--hold-out-benchmark"]);
    let benchmark = dataset("benchmark", &["--benchmark-objects-only"]);
    let (t, b) = (mesh_names(&training), mesh_names(&benchmark));
    assert!(!t.is_empty() && !b.is_empty());
    assert!(t.iter().all(|n| !b.contains(n)), "{t:?} and {b:?} share a mesh");
    assert!(b.iter().all(|n| suction_mesh::split::in_benchmark_half(n)), "{b:?}");
    assert_eq!(t.len() + b.len(), suction_mesh::procedural::builtin_names().len());

    let reseeded = dataset("seed5", &["--benchmark-objects-only", "--seed", "5"]);
    assert_eq!(mesh_names(&reseeded), b);
    assert_ne!(shard_bytes(&reseeded), shard_bytes(&benchmark));
    let (ok, log) =
        run(&["generate", "--preset", "tiny", "--hold-out-benchmark", "--benchmark-objects-only"]);
    assert!(!ok && log.contains("cannot be used with"), "{log}");
}

#[test]
fn a_subfolder_of_built_ins_is_held_out_by_the_shapes_own_names() {
    // `make meshes` writes meshes/ycb/ and meshes/procedural/; MESHES=meshes names the
    // built-ins `procedural/<shape>`, and HOLDOUT=1 must still leave the benchmark's out.
    let d = tempfile::tempdir().unwrap();
    let procedural = d.path().join("procedural").display().to_string();
    let (ok, log) = run(&["meshes", "export", &procedural]);
    assert!(ok, "{log}");
    let meshes = d.path().display().to_string();
    let out = d.path().join("out");
    let out_s = out.display().to_string();
    let (ok, log) = run(&[
        "generate",
        "--preset",
        "tiny",
        "--examples",
        "200",
        "--threads",
        "1",
        "--meshes",
        &meshes,
        "--hold-out-benchmark",
        "--out",
        &out_s,
    ]);
    assert!(ok, "{log}");
    let names = mesh_names(&out);
    assert!(names.iter().all(|n| n.starts_with("procedural/")), "{names:?}");
    assert!(names.iter().any(|n| n == "procedural/box_60x60x60"), "{names:?}");
    assert!(!names.iter().any(|n| suction_mesh::split::in_benchmark_half(n)), "{names:?}");
    assert_eq!(
        names.len() + suction_mesh::split::BENCHMARK_BUILTIN.len(),
        suction_mesh::procedural::builtin_names().len()
    );
}

#[test]
fn bad_input_gets_a_clear_error() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("flat.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let meshes = d.path().display().to_string();
    let out = d.path().join("out").display().to_string();
    let (ok, log) = run(&["generate", "--preset", "tiny", "--meshes", &meshes, "--out", &out]);
    assert!(!ok);
    assert!(log.contains("flat.obj") && log.contains("degenerate"), "{log}");
    let (ok, log) = run(&["generate", "--preset", "huge"]);
    assert!(!ok && log.contains("unknown preset \"huge\""), "{log}");
    let (ok, log) =
        run(&["explain", "--mesh", "sphere_r40", "--center", "0.5,0", "--radius-mm", "20"]);
    assert!(!ok && log.contains("misses the posed mesh"), "{log}");
}

#[test]
fn explain_prints_text_and_json() {
    let (ok, log) =
        run(&["explain", "--mesh", "box_120x80x30", "--center", "0,0", "--radius-mm", "20"]);
    assert!(ok, "{log}");
    assert!(log.contains("quality   0.0000") && log.contains("weights"), "{log}");
    let o = suction()
        .args([
            "explain",
            "--mesh",
            "box_120x80x30",
            "--center",
            "0.05,0",
            "--radius-mm",
            "20",
            "--json",
        ])
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["evaluation"]["quality"], 35.0);
    assert_eq!(v["evaluation"]["rotations"][0]["failure"]["check"], "vertex_miss");
}

#[test]
fn a_family_of_random_primitives_is_written_and_loads_as_a_mesh_folder() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path().join("family").display().to_string();
    let (ok, log) = run(&["meshes", "family", &dir, "--count", "3", "--seed", "2"]);
    assert!(ok && log.contains("wrote 3 primitives of family 2"), "{log}");
    let (ok, list) = run(&["meshes", "list", "--meshes", &dir]);
    assert!(ok, "{list}");
    let rows: Vec<&str> = list.lines().filter(|l| l.starts_with("family2_")).collect();
    assert_eq!(rows.len(), 3, "{list}");
    let (ok, log) = run(&["meshes", "family", &dir, "--count", "0"]);
    assert!(!ok && log.contains("--count 0"), "{log}");
}
