//! `suction scene` and `suction plan` end to end, as the README shows them.

use std::path::Path;
use std::process::Command;

fn run(args: &[&str]) -> (bool, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_suction")).args(args).output().unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).into_owned() + &String::from_utf8_lossy(&o.stdout),
    )
}

fn ok(args: &[&str]) -> String {
    let (success, out) = run(args);
    assert!(success, "suction {}: {out}", args.join(" "));
    out
}

fn p(dir: &Path, name: &str) -> String {
    dir.join(name).display().to_string()
}

#[test]
fn generate_render_plan_and_feedback() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    ok(&["scene", "generate", "--level", "1", "--seed", "6", "--out", &p(d, "s.json")]);
    ok(&["scene", "generate", "--level", "1", "--seed", "6", "--out", &p(d, "again.json")]);
    ok(&["scene", "generate", "--level", "1", "--seed", "2", "--out", &p(d, "other.json")]);
    let bytes = |n: &str| std::fs::read(d.join(n)).unwrap();
    assert_eq!(bytes("s.json"), bytes("again.json"), "same seed, same bytes");
    assert_ne!(bytes("s.json"), bytes("other.json"));
    ok(&["scene", "render", &p(d, "s.json"), "--out", &p(d, "s")]);
    ok(&["scene", "render", &p(d, "s.json"), "--out", &p(d, "s2")]);
    for f in ["depth.png", "cloud.ply", "intrinsics.json", "extrinsics.json"] {
        assert_eq!(bytes(&format!("s/{f}")), bytes(&format!("s2/{f}")), "{f} is deterministic");
    }

    let out = ok(&[
        "plan",
        "--cloud",
        &p(d, "s/cloud.ply"),
        "--radius-mm",
        "20",
        "--out",
        &p(d, "plan.json"),
        "--png",
        &p(d, "plan.png"),
        "--export",
        "suctionnet",
        &p(d, "plan.npz"),
    ]);
    assert!(out.contains("selected #") && out.contains("timings (ms): preprocess"), "{out}");
    let plan: serde_json::Value = serde_json::from_slice(&bytes("plan.json")).unwrap();
    assert_eq!(plan["top"].as_array().unwrap().len(), 10);
    assert_eq!(plan["scorer"], "plane-fit");
    assert_eq!(plan["counts"]["scored"], 2000);
    for k in ["preprocess", "sample", "crop", "score", "smooth", "select", "total"] {
        assert!(plan["timings_ms"][k].as_f64().unwrap() >= 0.0, "{k}");
    }
    assert!(bytes("plan.png").starts_with(b"\x89PNG"));
    assert!(bytes("plan.npz").starts_with(b"PK"), "an npz is a zip");

    // The depth path plans the same top ten as the cloud path.
    ok(&[
        "plan",
        "--depth",
        &p(d, "s/depth.png"),
        "--intrinsics",
        &p(d, "s/intrinsics.json"),
        "--out",
        &p(d, "plan-depth.json"),
    ]);
    let depth: serde_json::Value = serde_json::from_slice(&bytes("plan-depth.json")).unwrap();
    assert_eq!(depth["top"], plan["top"]);

    // The feedback loop through the state file.
    let state = p(d, "loop.json");
    let first = ok(&["plan", "--cloud", &p(d, "s/cloud.ply"), "--state", &state]);
    assert!(first.contains("(nearest-center)"), "{first}");
    let fb = ok(&["plan", "--feedback", "failed", "--state", &state]);
    assert!(fb.contains("next strategy: highest"), "{fb}");
    // The state remembers where the failed grasp was, and the next plan ranks it last.
    let saved: serde_json::Value = serde_json::from_slice(&bytes("loop.json")).unwrap();
    assert_eq!(saved["failed_at"].as_array().map(Vec::len), Some(1), "{saved}");
    let second = ok(&["plan", "--cloud", &p(d, "s/cloud.ply"), "--state", &state]);
    assert!(second.contains("(highest)"), "{second}");
    assert!(second.contains("failed since the last success"), "{second}");
    // A success (of another object: this cloud does not change) keeps the failure remembered
    // while the surface there stays put, unless told to forget at a success.
    ok(&["plan", "--feedback", "success", "--state", &state]);
    let saved: serde_json::Value = serde_json::from_slice(&bytes("loop.json")).unwrap();
    assert_eq!(saved["failed_before"].as_array().map(Vec::len), Some(1), "{saved}");
    let plan_again = |extra: &[&str]| {
        let st = p(d, "loop-copy.json");
        std::fs::copy(&state, &st).unwrap();
        let cloud = p(d, "s/cloud.ply");
        let mut args = vec!["plan", "--cloud", cloud.as_str(), "--state", st.as_str()];
        args.extend_from_slice(extra);
        ok(&args)
    };
    let kept = plan_again(&[]);
    assert!(kept.contains("failed before the last success"), "{kept}");
    let forgot = plan_again(&["--forget-failures", "on-success"]);
    assert!(!forgot.contains("failed before the last success"), "{forgot}");
}

#[test]
fn bad_input_is_named() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    let (success, out) = run(&["plan", "--cloud", &p(d, "missing.ply")]);
    assert!(!success && out.contains("missing.ply"), "{out}");
    std::fs::write(d.join("empty.ply"), "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n").unwrap();
    let (success, out) = run(&["plan", "--cloud", &p(d, "empty.ply")]);
    assert!(!success && out.contains("empty.ply") && out.contains("no valid points"), "{out}");
    let (success, out) = run(&["plan", "--cloud", &p(d, "empty.ply"), "--model", &p(d, "no-run")]);
    assert!(!success && out.contains("no-run"), "{out}");
    let (success, out) = run(&["plan", "--depth", &p(d, "d.png")]);
    assert!(!success && out.contains("--intrinsics"), "{out}");
    let (success, out) = run(&[
        "scene",
        "generate",
        "--level",
        "6",
        "--meshes",
        "builtin",
        "--out",
        &p(d, "s.json"),
    ]);
    assert!(!success && out.contains("level 6") && out.contains("YCB"), "{out}");
    let (success, out) = run(&["scene", "generate", "--level", "9", "--out", &p(d, "s.json")]);
    assert!(!success && out.contains("1–6"), "{out}");
}

#[test]
fn numpy_reads_the_suctionnet_export() {
    let py = std::env::var_os("SUCTION_PYTHON")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python"));
    if !py.exists() {
        assert!(std::env::var_os("CI").is_none(), "CI must provide numpy in .venv (make venv)");
        eprintln!("skipping: no Python at {} (run `make venv`)", py.display());
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    ok(&["scene", "generate", "--level", "1", "--seed", "3", "--out", &p(d, "s.json")]);
    ok(&["scene", "render", &p(d, "s.json"), "--out", &p(d, "s")]);
    ok(&[
        "plan",
        "--cloud",
        &p(d, "s/cloud.ply"),
        "--candidates",
        "500",
        "--export",
        "suctionnet",
        &p(d, "x.npz"),
    ]);
    let script = "import numpy as np, sys; a = np.load(sys.argv[1])['arr_0']; \
                  assert a.dtype == np.float32 and a.shape == (500, 7), (a.dtype, a.shape); \
                  assert (np.diff(a[:, 0]) <= 0).all() and (a[:, 0] >= 0).all() and (a[:, 0] <= 1).all(); \
                  assert np.allclose(np.linalg.norm(a[:, 1:4], axis=1), 1, atol=1e-5); \
                  assert (a[:, 6] > 0.5).all(); print('ok')";
    let o = Command::new(py).args(["-c", script, &p(d, "x.npz")]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_level_6_pile_generates_renders_and_plans_as_the_issue_asks() {
    let ycb = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/meshes/ycb");
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    // Level 6 needs the YCB objects; level 3 is the same pile of basic shapes, always there.
    let (level, meshes) = if ycb.is_dir() {
        ("6", ycb.display().to_string())
    } else {
        eprintln!("{} absent: checking level 3 instead of 6", ycb.display());
        ("3", "builtin".to_string())
    };
    let gen_args =
        ["scene", "generate", "--level", level, "--seed", "1", "--meshes", &meshes, "--out"];
    let out = ok(&[&gen_args[..], &[&p(d, "s.json")]].concat());
    assert!(out.contains(&format!("level {level}")), "{out}");
    ok(&["scene", "render", &p(d, "s.json"), "--out", &p(d, "s")]);
    for f in ["depth.png", "intrinsics.json", "cloud.ply"] {
        assert!(d.join("s").join(f).is_file(), "{f}");
    }
    // A pile may hide most of the table from RANSAC; the render's camera pose locates it.
    let out = ok(&[
        "plan",
        "--cloud",
        &p(d, "s/cloud.ply"),
        "--extrinsics",
        &p(d, "s/extrinsics.json"),
        "--out",
        &p(d, "plan.json"),
    ]);
    assert!(out.contains("selected #"), "{out}");
}
