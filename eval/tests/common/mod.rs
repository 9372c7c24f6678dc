//! Helpers shared by the integration tests.

use std::path::{Path, PathBuf};

/// The project's Python with pandas.
pub fn python() -> PathBuf {
    std::env::var_os("SUCTION_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python"))
}

/// Reads each CSV with `pandas.read_csv` and checks its row count and that each named column
/// is there; panics with pandas' message otherwise.
pub fn pandas_reads(files: &[(&Path, usize, &[&str])]) {
    let mut script = String::from("import pandas as pd\n");
    for (path, rows, cols) in files {
        script += &format!(
            "d = pd.read_csv({:?})\nassert len(d) == {rows}, ({:?}, len(d))\nfor c in {:?}: assert c in d.columns, ({:?}, c, list(d.columns))\n",
            path.display().to_string(),
            path.display().to_string(),
            cols,
            path.display().to_string()
        );
    }
    let out = std::process::Command::new(python()).arg("-c").arg(&script).output().expect("python");
    assert!(out.status.success(), "pandas: {}", String::from_utf8_lossy(&out.stderr));
}
