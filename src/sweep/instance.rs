//! A sweep's instances are [`crate::instance::Instance`]s: the type lives below the backends,
//! which take them; this path is kept for the callers that name it here.

pub use crate::instance::Instance;
