//! The study beyond one machine. `ksgn reproduce --plan DIR` makes the dataset, prep and
//! knowledge graphs here (they are cheap), then writes each run's config and, in `DIR`, the runs
//! as independent tasks: a SLURM job array (`study.sbatch`) and a job list for GNU parallel
//! (`jobs.txt`), both calling `task.sh N` (train run N, resuming, then evaluate it on the test
//! split). `ksgn reproduce --collect` ([`Collect`]) then builds the tables from the finished run
//! directories. Nothing here schedules: SLURM or parallel runs the tasks.

use crate::{create_dir_all, prepare_study, write_atomic, Launcher, ReproduceOptions, Result, StudyError};
use ksgn_run::TrainConfig;
use std::fmt::Write as _;
use std::path::Path;

/// The config a run is trained with, beside its run directory (the study's child trainers and
/// the plan's tasks read the same file).
pub const REQUESTED_CONFIG: &str = "requested.toml";

/// Writes the plan of `opts`'s study into `dir`; `exe` is the `ksgn` binary the tasks call (the
/// `KSGN` environment variable overrides it) and `collect` the command that builds the tables
/// afterwards. Returns a short summary.
pub fn write_plan(opts: &ReproduceOptions, dir: &Path, exe: &Path, collect: &str) -> Result<String> {
    let study = prepare_study(opts)?;
    create_dir_all(&dir.join("logs"))?;
    let mut configs = Vec::new();
    for (_, _, _, cfg) in &study.jobs {
        create_dir_all(&cfg.out)?;
        let requested = cfg.out.join(REQUESTED_CONFIG);
        cfg.save(&requested)?;
        configs.push(requested);
    }
    // Relative paths in the configs are relative to where the study was planned.
    let cwd = std::env::current_dir().map_err(ksgn_plumbing::IoError::at(Path::new(".")))?;
    let abs = |p: &Path| if p.is_absolute() { p.to_path_buf() } else { cwd.join(p) };
    let dir = abs(dir);
    let n = configs.len();

    let mut task = format!(
        "#!/usr/bin/env bash\n\
         # Task N (0..{last}) of the ksgn study planned by `{command}`:\n\
         # trains run N (resuming whatever its directory holds), then evaluates its best checkpoint\n\
         # on the test split. Written by `ksgn reproduce --plan`; run by study.sbatch or jobs.txt.\n\
         set -euo pipefail\n\
         KSGN=\"${{KSGN:-{exe}}}\"\n\
         cd {cwd}\n\
         configs=(\n",
        last = n.saturating_sub(1),
        command = opts.command,
        exe = quote(exe),
        cwd = quote(&cwd),
    );
    for c in &configs {
        let _ = writeln!(task, "  {}", quote(c));
    }
    task.push_str(
        &")\n\
         n=\"${1:?usage: task.sh N (a task number)}\"\n\
         cfg=\"${configs[$n]:?no task $n in this plan}\"\n\
         run=\"$(dirname \"$cfg\")\"\n\
         \"$KSGN\" train --resume --extend --device {device} --config \"$cfg\"\n\
         \"$KSGN\" eval --checkpoint \"$run\" --split test --device {device} --out \"$run/eval-test\"\n"
            .replace("{device}", &opts.device.to_string()),
    );
    let sbatch = format!(
        "#!/usr/bin/env bash\n\
         # The ksgn study as a SLURM job array: one task per run. Add your site's partition and time\n\
         # limit, then `sbatch {script}`; when every task has finished, `bash {collect_sh}`.\n\
         #SBATCH --job-name=ksgn-study\n\
         #SBATCH --array=0-{last}\n\
         #SBATCH --cpus-per-task={threads}\n\
         #SBATCH --output={logs}/%A_%a.log\n{gres}\
         exec bash {task_sh} \"${{SLURM_ARRAY_TASK_ID:?not a SLURM array task}}\"\n",
        script = dir.join("study.sbatch").display(),
        collect_sh = dir.join("collect.sh").display(),
        last = n.saturating_sub(1),
        threads = opts.threads.max(1),
        logs = dir.join("logs").display(),
        // A CUDA plan asks SLURM for one GPU per task (the task uses the device it names).
        gres = if matches!(opts.device, ksgn_model::DeviceChoice::Cpu) { "" } else { "#SBATCH --gres=gpu:1\n" },
        task_sh = quote(&dir.join("task.sh")),
    );
    let jobs: String = (0..n).map(|i| format!("bash {} {i}\n", quote(&dir.join("task.sh")))).collect();
    let collect_sh = format!("#!/usr/bin/env bash\nset -euo pipefail\ncd {}\n{collect}\n", quote(&cwd));
    for (name, text) in [("task.sh", task), ("study.sbatch", sbatch), ("jobs.txt", jobs), ("collect.sh", collect_sh)] {
        write_atomic(&dir.join(name), text.as_bytes())?;
    }
    Ok(format!(
        "{n} tasks in {d}: `sbatch {d}/study.sbatch` (SLURM) or `parallel -j {jobs} < {d}/jobs.txt` (GNU parallel), \
         then `bash {d}/collect.sh`",
        d = dir.display(),
        jobs = opts.jobs.max(1),
    ))
}

/// The launcher of `--collect`: trains nothing, so a run the plan's tasks have not finished is an
/// error naming it.
pub struct Collect;

impl Launcher for Collect {
    fn train(&self, cfg: &TrainConfig) -> Result<()> {
        Err(StudyError::Launch {
            msg: format!(
                "{} is not finished (no test evaluation at {} iterations): run its task of the plan, then collect again",
                cfg.out.display(),
                cfg.optim.iterations
            ),
        })
    }
}

/// `w` as one POSIX shell word (quoted only when it needs to be).
pub fn shell_word(w: &str) -> String {
    if !w.is_empty() && w.bytes().all(|b| b.is_ascii_alphanumeric() || b"-_./=:,+@%".contains(&b)) {
        w.to_string()
    } else {
        format!("'{}'", w.replace('\'', r"'\''"))
    }
}

fn quote(p: &Path) -> String {
    shell_word(&p.display().to_string())
}

#[cfg(test)]
mod tests {
    #[test]
    fn paths_are_single_shell_words() {
        assert_eq!(super::quote(std::path::Path::new("/a b/it's")), r"'/a b/it'\''s'");
        assert_eq!(super::shell_word("--seeds=3"), "--seeds=3");
        assert_eq!(super::shell_word(""), "''");
    }
}
