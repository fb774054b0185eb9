//! Progress reporting from long library work without the library printing anything: the caller
//! passes an implementation (the CLI's draws indicatif bars).

/// Receives the stages of a long computation and the units of work done in each.
pub trait Progress: Sync {
    /// A new stage starts with `total` units of work.
    fn start(&self, stage: &str, total: u64);
    /// One unit of the current stage is done.
    fn advance(&self);
    /// The current stage is done.
    fn finish(&self);
}

/// Reports nothing.
pub struct NoProgress;

impl Progress for NoProgress {
    fn start(&self, _stage: &str, _total: u64) {}
    fn advance(&self) {}
    fn finish(&self) {}
}
