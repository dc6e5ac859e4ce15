//! Writers of results: Parquet tables, PNG plots and heatmaps, Markdown summaries. They know
//! nothing of physics: they read [`RunMetrics::columns`](crate::sim::metrics::RunMetrics::columns)
//! and [`Trace`](crate::sim::trace::Trace) rows.

pub mod charts;
pub mod heatmap;
pub mod labels;
pub mod parquet;
pub mod plots;

pub use self::parquet::OutputError;
pub mod summary;

/// A fresh folder under the system temp dir for one unit test of the writers.
#[cfg(test)]
pub(crate) fn test_dir(name: &str) -> std::path::PathBuf {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos();
    let dir = std::env::temp_dir().join(format!("ffsweep-{name}-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
