//! Cluster batch jobs: a Slurm job array that generates shard ranges, and a dependent job
//! that verifies and finalizes.
//!
//! Task `t` of `T` generates shards `[t·S/T, (t+1)·S/T)`. A task that is killed, preempted
//! or requeued simply runs again: shards already complete are verified and skipped. The
//! same split works for a Kubernetes Indexed Job with `JOB_COMPLETION_INDEX` as `t`.

use std::path::Path;

/// The shards of task `task` of `tasks` in a dataset of `shards` shards.
pub fn task_shards(task: u64, tasks: u64, shards: u64) -> std::ops::Range<u64> {
    let tasks = tasks.max(1);
    (task * shards / tasks)..((task + 1) * shards / tasks)
}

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

/// The array script: each task generates its shard range into `out`.
pub fn array_script(job: &SlurmJob, suction: &Path, out: &Path) -> String {
    let command = format!(
        "exec {} generate --out {} --tasks {} --task \"$SLURM_ARRAY_TASK_ID\" --threads \"${{SLURM_CPUS_PER_TASK:-1}}\"",
        quote(suction),
        quote(out),
        job.tasks
    );
    job_array_script(job, &out.join("slurm"), &command)
}

/// The final job: verifies every shard and writes the manifest and `_SUCCESS`.
pub fn finalize_script(job: &SlurmJob, suction: &Path, out: &Path) -> String {
    let lines = [
        format!("{} finalize --out {}", quote(suction), quote(out)),
        format!("exec {} verify --out {}", quote(suction), quote(out)),
    ];
    follow_up_script(job, "finalize", &out.join("slurm"), &lines)
}

/// Submits the array script `array`, then `after` to run once every task succeeded
/// (`--dependency=afterok`). Returns both job ids, or sbatch's message.
pub fn submit_chain(array: &Path, after: &Path) -> Result<(String, String), String> {
    let sbatch = |args: &[&str]| -> Result<String, String> {
        let o = std::process::Command::new("sbatch")
            .args(args)
            .output()
            .map_err(|e| format!("running sbatch (is Slurm installed?): {e}"))?;
        if !o.status.success() {
            return Err(format!(
                "sbatch {}: {}",
                args.join(" "),
                String::from_utf8_lossy(&o.stderr).trim()
            ));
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
    fn tasks_cover_every_shard_once() {
        for (tasks, shards) in [(1, 5), (3, 10), (7, 3), (230, 230), (16, 230)] {
            let mut next = 0;
            for t in 0..tasks {
                let r = task_shards(t, tasks, shards);
                assert_eq!(r.start, next);
                next = r.end;
            }
            assert_eq!(next, shards);
        }
    }

    #[test]
    fn scripts_use_the_array_index_and_quote_paths() {
        let job = SlurmJob {
            name: "d".into(),
            tasks: 4,
            parallel: 2,
            cpus_per_task: 2,
            time: "01:00:00".into(),
            extra: vec!["--partition=debug".into()],
        };
        let s = array_script(&job, Path::new("/opt/suction"), Path::new("/data/it's"));
        assert!(s.contains("#SBATCH --array=0-3%2"));
        assert!(s.contains("--task \"$SLURM_ARRAY_TASK_ID\""));
        assert!(s.contains("'/data/it'\\''s'"));
        assert!(s.contains("#SBATCH --partition=debug"));
        assert!(
            finalize_script(&job, Path::new("/opt/suction"), Path::new("/d"))
                .contains("finalize --out '/d'")
        );
    }
}
