//! Writers of results: Parquet tables, PNG plots and heatmaps, Markdown summaries. They know
//! nothing of physics: they read [`RunMetrics::columns`](crate::sim::metrics::RunMetrics::columns)
//! and [`Trace`](crate::sim::trace::Trace) rows.

pub mod heatmap;
pub mod parquet;
pub mod plots;

pub use self::parquet::OutputError;
pub mod summary;
