//! Slurm job arrays for the toolkit's long jobs: a job array whose tasks each run one shell
//! line with their index (`$SLURM_ARRAY_TASK_ID`), and a follow-up job that runs once every task
//! succeeded. Dataset generation (shard ranges → finalize), architecture sweeps (members →
//! report) and the picking benchmark use the same three steps: [`job_array_script`] and
//! [`follow_up_script`] write the scripts, [`write_chain`] writes them into a folder and either
//! prints the `sbatch` line or submits both ([`submit_chain`]).
//!
//! Every task must be safe to run again: Slurm requeues tasks on node failure or preemption,
//! and each stage of the toolkit verifies and skips finished work.

use std::path::{Path, PathBuf};

/// Settings of a batch submission.
#[derive(Debug, Clone)]
pub struct SlurmJob {
    /// Job name.
    pub name: String,
    /// Array tasks.
    pub tasks: u64,
    /// Tasks running at once (`%K`).
    pub parallel: u64,
    /// CPUs per task.
    pub cpus_per_task: u32,
    /// Wall-time limit per task (`HH:MM:SS`).
    pub time: String,
    /// Extra `#SBATCH` lines (partition, account, …), without the prefix.
    pub extra: Vec<String>,
}

/// A path quoted for the shell.
pub fn quote(p: &Path) -> String {
    let s = p.display().to_string();
    format!("'{}'", s.replace('\'', "'\\''"))
}

/// A job-array script: every task runs the shell line `command`, which reads its index from
/// `$SLURM_ARRAY_TASK_ID`. Logs go to `log_dir/%A_%a.log`. Tasks are requeued on node
/// failure or preemption, so `command` must be safe to run again (every stage's is: finished
/// work is verified and skipped).
pub fn job_array_script(job: &SlurmJob, log_dir: &Path, command: &str) -> String {
    let mut s = String::from("#!/bin/bash\n");
    s += &format!("#SBATCH --job-name={}\n", job.name);
    s += &format!("#SBATCH --array=0-{}%{}\n", job.tasks.saturating_sub(1), job.parallel.max(1));
    s += &format!("#SBATCH --cpus-per-task={}\n", job.cpus_per_task);
    s += &format!("#SBATCH --time={}\n", job.time);
    s += "#SBATCH --requeue\n";
    s += &format!("#SBATCH --output={}/%A_%a.log\n", log_dir.display());
    for e in &job.extra {
        s += &format!("#SBATCH {e}\n");
    }
    s += "set -euo pipefail\n";
    s += "# A requeued task starts over; finished work is verified and skipped.\n";
    s += command;
    s += "\n";
    s
}

/// A single job (named `<job.name>-<suffix>`, one CPU) that runs the shell `lines`.
pub fn follow_up_script(job: &SlurmJob, suffix: &str, log_dir: &Path, lines: &[String]) -> String {
    let mut s = String::from("#!/bin/bash\n");
    s += &format!("#SBATCH --job-name={}-{suffix}\n", job.name);
    s += "#SBATCH --cpus-per-task=1\n";
    s += &format!("#SBATCH --output={}/{suffix}-%j.log\n", log_dir.display());
    for e in &job.extra {
        s += &format!("#SBATCH {e}\n");
    }
    s += "set -euo pipefail\n";
    for l in lines {
        s += l;
        s += "\n";
    }
    s
}

/// Why writing or submitting a chain failed.
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    /// A script could not be written.
    #[error("writing {}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The reason.
        #[source]
        source: std::io::Error,
    },
    /// `sbatch` could not be started.
    #[error("running sbatch (is Slurm installed?)")]
    NoSbatch(#[source] std::io::Error),
    /// `sbatch` refused a script.
    #[error("sbatch {args}: {stderr}")]
    Refused {
        /// Its arguments.
        args: String,
        /// What it printed.
        stderr: String,
    },
}

/// A written chain: the array script and the follow-up script, and their job ids once
/// submitted.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Chain {
    /// The array script.
    pub array: PathBuf,
    /// The follow-up script.
    pub after: PathBuf,
    /// `(array job id, follow-up job id)` when submitted.
    pub submitted: Option<(String, String)>,
}

/// Writes `array` and `after` (file name, script) into `dir`, says so on stderr, and either
/// prints the `sbatch` line that submits them or, with `submit`, submits them.
pub fn write_chain(
    dir: &Path,
    array: (&str, &str),
    after: (&str, &str),
    submit: bool,
) -> Result<Chain, BatchError> {
    std::fs::create_dir_all(dir)
        .map_err(|source| BatchError::Write { path: dir.into(), source })?;
    let write = |(name, text): (&str, &str)| {
        let path = dir.join(name);
        std::fs::write(&path, text)
            .map_err(|source| BatchError::Write { path: path.clone(), source })?;
        Ok::<_, BatchError>(path)
    };
    let (array, after) = (write(array)?, write(after)?);
    eprintln!("wrote {} and {}", array.display(), after.display());
    if !submit {
        eprintln!(
            "submit with: jid=$(sbatch --parsable {}) && sbatch --dependency=afterok:$jid {}",
            array.display(),
            after.display()
        );
        return Ok(Chain { array, after, submitted: None });
    }
    let ids = submit_chain(&array, &after)?;
    Ok(Chain { array, after, submitted: Some(ids) })
}

/// Submits the array script `array`, then `after` to run once every task succeeded
/// (`--dependency=afterok`). Returns both job ids.
pub fn submit_chain(array: &Path, after: &Path) -> Result<(String, String), BatchError> {
    let sbatch = |args: &[&str]| -> Result<String, BatchError> {
        let o = std::process::Command::new("sbatch")
            .args(args)
            .output()
            .map_err(BatchError::NoSbatch)?;
        if !o.status.success() {
            return Err(BatchError::Refused {
                args: args.join(" "),
                stderr: String::from_utf8_lossy(&o.stderr).trim().to_string(),
            });
        }
        Ok(String::from_utf8_lossy(&o.stdout).trim().split(';').next().unwrap_or("").to_string())
    };
    let jid = sbatch(&["--parsable", &array.to_string_lossy()])?;
    let fid =
        sbatch(&["--parsable", &format!("--dependency=afterok:{jid}"), &after.to_string_lossy()])?;
    Ok((jid, fid))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scripts_quote_paths_and_carry_the_settings() {
        let job = SlurmJob {
            name: "d".into(),
            tasks: 4,
            parallel: 2,
            cpus_per_task: 2,
            time: "01:00:00".into(),
            extra: vec!["--partition=debug".into()],
        };
        let s = job_array_script(&job, Path::new("/log"), "run --index \"$SLURM_ARRAY_TASK_ID\"");
        assert!(s.contains("#SBATCH --array=0-3%2") && s.contains("#SBATCH --requeue"));
        assert!(s.contains("#SBATCH --partition=debug") && s.contains("#SBATCH --cpus-per-task=2"));
        assert_eq!(quote(Path::new("/data/it's")), "'/data/it'\\''s'");
        let d = std::env::temp_dir().join(format!("suction-batch-{}", std::process::id()));
        let c = write_chain(&d, ("a.sbatch", &s), ("b.sbatch", "#!/bin/bash\n"), false).unwrap();
        assert_eq!(std::fs::read_to_string(&c.array).unwrap(), s);
        assert!(c.submitted.is_none());
        std::fs::remove_dir_all(&d).unwrap();
    }
}
