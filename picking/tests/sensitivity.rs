//! Every sensitivity file in `docs/sensitivity/` is episode settings a benchmark runs with.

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
