//! Commands run in the background, for the tests that kill one part-way and resume it, or
//! race a second against it.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// `ffsweep COMMAND CONFIG --out OUT --threads 1` started in the background, its standard
/// output discarded and its standard error as `stderr` says.
pub fn spawn(command: &str, config: &Path, out: &Path, stderr: Stdio) -> Child {
    Command::new(env!("CARGO_BIN_EXE_ffsweep"))
        .args([
            command,
            config.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--threads",
            "1",
        ])
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()
        .unwrap()
}

/// Poll `ready` every 5 ms until it holds; fails the test with `what` after `limit`.
pub fn wait_until(limit: Duration, what: &str, mut ready: impl FnMut() -> bool) {
    let start = Instant::now();
    while !ready() {
        assert!(start.elapsed() < limit, "{what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The `.parquet` files in `dir` (0 while it does not exist).
pub fn parquet_files(dir: &Path) -> usize {
    std::fs::read_dir(dir).map_or(0, |r| {
        r.filter_map(Result::ok)
            .filter(|e| e.path().extension().is_some_and(|x| x == "parquet"))
            .count()
    })
}

/// Start `ffsweep COMMAND CONFIG --out OUT --threads 1`, SIGKILL it once it has written
/// `chunks` chunk files (within two minutes) and wait for it; returns the chunk files it left.
pub fn kill_after_chunks(command: &str, config: &Path, out: &Path, chunks: usize) -> usize {
    let mut child = spawn(command, config, out, Stdio::null());
    let dir = out.join("chunks");
    wait_until(Duration::from_secs(120), "no chunk was written", || {
        parquet_files(&dir) >= chunks
    });
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    parquet_files(&dir)
}
