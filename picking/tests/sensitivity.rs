//! Episode settings a benchmark runs with: every sensitivity file in `docs/sensitivity/` is one,
//! and a benchmark refuses settings it cannot run.

use suction_picking::EpisodeConfig;

#[test]
fn every_sensitivity_file_reads_as_episode_settings_without_a_problem() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/sensitivity");
    let mut read = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let text = std::fs::read_to_string(&path).unwrap();
            let cfg: EpisodeConfig = toml::from_str(&text)
                .unwrap_or_else(|e| panic!("{}: not episode settings: {e}", path.display()));
            assert_eq!(cfg.problem(), None, "{}", path.display());
            assert_ne!(cfg, EpisodeConfig::default(), "{} changes nothing", path.display());
            read += 1;
        }
    }
    assert!(read >= 8, "{read} sensitivity files in {}", dir.display());
}

#[test]
fn a_benchmark_with_a_stop_share_for_no_planner_is_refused_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = suction_picking::BenchConfig::new(
        vec![1],
        vec![suction_picking::planners::PlannerKind::PatchMetric],
        1,
    );
    cfg.episode.give_up_share_of.insert("cnnbcl".into(), 0.5);
    let err = suction_picking::Bench::create(dir.path(), cfg).err().expect("refused").to_string();
    assert!(err.contains("bench.toml") && err.contains("no planner \"cnnbcl\""), "{err}");
    assert!(!dir.path().join("bench.toml").exists());
}
