//! `raystream trace`. (Being written.)

/// Arguments of `raystream trace`.
#[derive(clap::Args)]
pub struct TraceArgs {}

/// Runs `raystream trace`.
pub fn run(_args: TraceArgs) -> anyhow::Result<()> {
    anyhow::bail!("trace is not written yet")
}
