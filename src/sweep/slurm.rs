//! Slurm job arrays: a script that runs one shard per array task and a merge script that
//! depends on the array, written into `RESULTS/slurm/`, and their submission with `sbatch`.
//! Every value written into a script is checked (Slurm's syntax for times, memory, partition
//! and account names; no whitespace, quotes or control characters in paths that go into
//! `#SBATCH` lines) or shell-quoted, so no option can add lines to a script.

use super::load::load_sweep;
use super::manifest::{manifest_for, write_text, Origin, ORIGIN_FILE};
use crate::backend::gpu::BackendChoice;
use crate::error::Error;
use std::path::{Path, PathBuf};

/// Options of `ffsweep slurm`.
#[derive(Clone, Debug)]
pub struct SlurmRequest {
    pub config: PathBuf,
    pub shards: u64,
    /// Results folder, shared by all nodes (default: results/NAME).
    pub out: Option<PathBuf>,
    pub partition: Option<String>,
    pub gpus_per_task: Option<u32>,
    pub cpus_per_task: Option<u32>,
    /// Time limit per array task (Slurm syntax).
    pub time: Option<String>,
    pub account: Option<String>,
    /// Memory per task (Slurm syntax, e.g. 4G).
    pub mem: Option<String>,
    /// Partition of the merge job (default: the cluster's default partition; the merge needs
    /// one CPU, no GPU).
    pub merge_partition: Option<String>,
    /// Time limit of the merge job (default: 1 hour).
    pub merge_time: Option<String>,
    pub backend: BackendChoice,
    /// The ffsweep binary the scripts run (default: this one).
    pub exe: Option<PathBuf>,
}

impl SlurmRequest {
    /// A request of `shards` shards of `config` with every option at its default.
    pub fn new(config: impl Into<PathBuf>, shards: u64) -> SlurmRequest {
        SlurmRequest {
            config: config.into(),
            shards,
            out: None,
            partition: None,
            gpus_per_task: None,
            cpus_per_task: None,
            time: None,
            account: None,
            mem: None,
            merge_partition: None,
            merge_time: None,
            backend: BackendChoice::Cpu,
            exe: None,
        }
    }
}

/// The scripts written.
#[derive(Clone, Debug)]
pub struct SlurmScripts {
    pub shards_script: PathBuf,
    pub merge_script: PathBuf,
    /// The two commands that submit them (the merge's dependency filled in by `--submit`).
    pub commands: [String; 2],
    pub warnings: Vec<String>,
}

/// Largest job array Slurm accepts by default (`MaxArraySize` = 1001).
pub const DEFAULT_MAX_ARRAY_SIZE: u64 = 1000;

fn backend_name(b: BackendChoice) -> &'static str {
    match b {
        BackendChoice::Cpu => "cpu",
        BackendChoice::Gpu => "gpu",
        BackendChoice::Auto => "auto",
    }
}

/// Quote `text` for a POSIX shell.
pub fn shell_quote(text: &str) -> String {
    format!("'{}'", text.replace('\'', "'\\''"))
}

/// Check a Slurm name (partition, account): letters, digits, `_`, `-`, `.`, and `,` between
/// names of a list.
pub fn check_slurm_name(option: &str, value: &str) -> Result<(), Error> {
    let ok = !value.is_empty()
        && value.len() <= 200
        && value
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | ','));
    if ok {
        Ok(())
    } else {
        Err(Error::input(
            option,
            None,
            format!("expected a Slurm name (letters, digits, `_`, `-`, `.`, `,`), got {value:?}"),
        ))
    }
}

/// Check a Slurm time limit: `M`, `M:S`, `H:M:S`, `D-H`, `D-H:M`, `D-H:M:S`, or `UNLIMITED`.
pub fn check_slurm_time(option: &str, value: &str) -> Result<(), Error> {
    let numbers = |t: &str, most: usize| {
        let parts: Vec<&str> = t.split(':').collect();
        parts.len() <= most
            && parts
                .iter()
                .all(|p| !p.is_empty() && p.len() <= 6 && p.bytes().all(|b| b.is_ascii_digit()))
    };
    let ok = matches!(value, "UNLIMITED" | "INFINITE" | "unlimited" | "infinite")
        || match value.split_once('-') {
            Some((days, rest)) => {
                !days.is_empty()
                    && days.len() <= 4
                    && days.bytes().all(|b| b.is_ascii_digit())
                    && numbers(rest, 3)
            }
            None => numbers(value, 3),
        };
    if ok {
        Ok(())
    } else {
        Err(Error::input(
            option,
            None,
            format!(
                "expected a Slurm time limit such as 90, 02:00:00 or 1-12:00:00, got {value:?}"
            ),
        ))
    }
}

/// Check a Slurm memory size: digits with an optional unit K, M, G or T.
pub fn check_slurm_memory(option: &str, value: &str) -> Result<(), Error> {
    let digits = value.trim_end_matches(['K', 'M', 'G', 'T']);
    let ok = !digits.is_empty()
        && digits.len() <= 12
        && value.len() - digits.len() <= 1
        && digits.bytes().all(|b| b.is_ascii_digit());
    if ok {
        Ok(())
    } else {
        Err(Error::input(
            option,
            None,
            format!("expected a Slurm memory size such as 4000, 4G or 512M, got {value:?}"),
        ))
    }
}

/// Check a path that goes into an `#SBATCH` line (where it cannot be quoted).
fn check_script_path(what: &str, path: &Path) -> Result<(), Error> {
    let text = path.display().to_string();
    if text
        .chars()
        .any(|c| c.is_whitespace() || c.is_control() || matches!(c, '"' | '\'' | '\\'))
    {
        return Err(Error::input(
            text.clone(),
            None,
            format!("the {what} path goes into #SBATCH lines, so it may not hold whitespace, quotes, backslashes or control characters"),
        ));
    }
    Ok(())
}

/// Write the job-array and merge scripts of `req` (and `origin.toml`, so that `ffsweep status`
/// knows the sweep before any shard starts). Nothing is written when an option is refused.
pub fn write_scripts(req: &SlurmRequest) -> Result<SlurmScripts, Error> {
    if req.shards == 0 {
        return Err(Error::input(
            "--shards",
            None,
            "expected at least 1 shard, got 0",
        ));
    }
    for (option, value) in [
        ("--partition", &req.partition),
        ("--account", &req.account),
        ("--merge-partition", &req.merge_partition),
    ] {
        if let Some(v) = value {
            check_slurm_name(option, v)?;
        }
    }
    for (option, value) in [("--time", &req.time), ("--merge-time", &req.merge_time)] {
        if let Some(v) = value {
            check_slurm_time(option, v)?;
        }
    }
    if let Some(m) = &req.mem {
        check_slurm_memory("--mem", m)?;
    }
    if req.gpus_per_task == Some(0) || req.cpus_per_task == Some(0) {
        return Err(Error::input(
            if req.gpus_per_task == Some(0) {
                "--gpus-per-task"
            } else {
                "--cpus-per-task"
            },
            None,
            "expected at least 1",
        ));
    }
    let loaded = load_sweep(&req.config)?;
    let name = &loaded.config.name;
    let manifest = manifest_for(&loaded.config, &loaded.urdf_text, None);
    let mut warnings = Vec::new();
    if req.shards > manifest.chunks {
        warnings.push(format!(
            "{} shards for {} chunks: {} array tasks will have nothing to do (lower --shards, or a smaller sweep.chunk_size)",
            req.shards,
            manifest.chunks,
            req.shards - manifest.chunks
        ));
    }
    if req.shards > DEFAULT_MAX_ARRAY_SIZE {
        warnings.push(format!(
            "{} array tasks: Slurm refuses arrays larger than its MaxArraySize (1001 unless the cluster sets more)",
            req.shards
        ));
    }
    let out = super::job::default_out(req.out.as_deref(), name);
    std::fs::create_dir_all(out.join("slurm")).map_err(|e| Error::cannot_write_folder(&out, &e))?;
    let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let (config, out_abs) = (abs(&req.config), abs(&out));
    check_script_path("results folder", &out_abs)?;
    let exe = match &req.exe {
        Some(e) => e.clone(),
        None => std::env::current_exe().map_err(|e| Error::Runtime(e.to_string()))?,
    };
    let q = |p: &Path| shell_quote(&p.display().to_string());

    let mut common = String::new();
    if let Some(a) = &req.account {
        common.push_str(&format!("#SBATCH --account={a}\n"));
    }
    if let Some(m) = &req.mem {
        common.push_str(&format!("#SBATCH --mem={m}\n"));
    }
    let mut shard_options = common.clone();
    if let Some(p) = &req.partition {
        shard_options.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    if let Some(t) = &req.time {
        shard_options.push_str(&format!("#SBATCH --time={t}\n"));
    }
    shard_options.push_str("#SBATCH --ntasks=1\n");
    if let Some(g) = req.gpus_per_task {
        shard_options.push_str(&format!("#SBATCH --gpus-per-task={g}\n"));
    }
    if let Some(c) = req.cpus_per_task {
        shard_options.push_str(&format!("#SBATCH --cpus-per-task={c}\n"));
    }
    let mut merge_options = common;
    if let Some(p) = &req.merge_partition {
        merge_options.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    merge_options.push_str(&format!(
        "#SBATCH --time={}\n",
        req.merge_time.as_deref().unwrap_or("01:00:00")
    ));
    merge_options.push_str("#SBATCH --ntasks=1\n");
    let n = req.shards;
    let shards_script = format!(
        "#!/bin/bash\n\
         # One shard of sweep `{name}` per array task; written by `ffsweep slurm`.\n\
         #SBATCH --job-name=ffsweep-{name}\n\
         #SBATCH --array=1-{n}\n\
         #SBATCH --output={out}/slurm/shard-%A_%a.log\n\
         {shard_options}\
         set -euo pipefail\n\
         # A rerun of a task resumes its shard: finished chunks are kept.\n\
         exec {exe} sweep {config} --shard \"${{SLURM_ARRAY_TASK_ID}}/{n}\" --out {out_q} --backend {backend}${{SLURM_CPUS_PER_TASK:+ --threads $SLURM_CPUS_PER_TASK}}\n",
        out = out_abs.display(),
        out_q = q(&out_abs),
        exe = q(&exe),
        config = q(&config),
        backend = backend_name(req.backend),
    );
    let merge_script = format!(
        "#!/bin/bash\n\
         # Merge of sweep `{name}` once every shard is done; written by `ffsweep slurm`.\n\
         #SBATCH --job-name=ffsweep-{name}-merge\n\
         #SBATCH --output={out}/slurm/merge-%j.log\n\
         {merge_options}\
         set -euo pipefail\n\
         exec {exe} merge {out_q}\n",
        out = out_abs.display(),
        exe = q(&exe),
        out_q = q(&out_abs),
    );
    let shards_path = out.join("slurm").join("shards.sbatch");
    let merge_path = out.join("slurm").join("merge.sbatch");
    write_text(&shards_path, &shards_script)?;
    write_text(&merge_path, &merge_script)?;
    let origin = Origin {
        config,
        limit: None,
    };
    write_text(
        &out.join(ORIGIN_FILE),
        &toml::to_string(&origin).map_err(|e| Error::Runtime(e.to_string()))?,
    )?;
    let commands = [
        format!("sbatch --parsable {}", q(&abs(&shards_path))),
        format!(
            "sbatch --dependency=afterok:<array job id> {}",
            q(&abs(&merge_path))
        ),
    ];
    Ok(SlurmScripts {
        shards_script: shards_path,
        merge_script: merge_path,
        commands,
        warnings,
    })
}

/// Submit the scripts with `sbatch`: the array, then the merge after it succeeds. Returns the
/// job ids (array, merge).
pub fn submit(scripts: &SlurmScripts) -> Result<(String, String), Error> {
    let sbatch = |extra: &[String], script: &Path| -> Result<String, Error> {
        let output = std::process::Command::new("sbatch")
            .arg("--parsable")
            .args(extra)
            .arg(script)
            .output()
            .map_err(|e| Error::Runtime(format!("cannot run sbatch: {e}")))?;
        if !output.status.success() {
            return Err(Error::Runtime(format!(
                "sbatch {} failed: {}",
                script.display(),
                String::from_utf8_lossy(&output.stderr).trim()
            )));
        }
        Ok(String::from_utf8_lossy(&output.stdout)
            .trim()
            .split(';')
            .next()
            .unwrap_or("")
            .to_string())
    };
    let array = sbatch(&[], &scripts.shards_script)?;
    let merge = sbatch(
        &[format!("--dependency=afterok:{array}")],
        &scripts.merge_script,
    )?;
    Ok((array, merge))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slurm_values_are_checked() {
        for good in [
            "90",
            "02:00:00",
            "1-12",
            "1-12:30",
            "1-12:30:00",
            "UNLIMITED",
            "5:00",
        ] {
            assert!(check_slurm_time("--time", good).is_ok(), "{good}");
        }
        for bad in [
            "",
            "2h",
            "02:00:00\n#SBATCH --x",
            "1-",
            "-1",
            "1:2:3:4",
            "a b",
        ] {
            assert!(check_slurm_time("--time", bad).is_err(), "{bad:?}");
        }
        for good in ["gpu", "cpu-short,gpu", "a.b_c"] {
            assert!(check_slurm_name("--partition", good).is_ok(), "{good}");
        }
        for bad in ["", "gpu\n#SBATCH --wrap=x", "a b", "a;b", "$(x)"] {
            assert!(check_slurm_name("--partition", bad).is_err(), "{bad:?}");
        }
        for good in ["4000", "4G", "512M"] {
            assert!(check_slurm_memory("--mem", good).is_ok(), "{good}");
        }
        for bad in ["", "G", "4GB", "4G\n"] {
            assert!(check_slurm_memory("--mem", bad).is_err(), "{bad:?}");
        }
        assert_eq!(shell_quote("a'b"), "'a'\\''b'");
    }
}
