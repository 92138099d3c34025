//! `raystream render`. (Being written.)

/// Arguments of `raystream render`.
#[derive(clap::Args)]
pub struct RenderArgs {}

/// Runs `raystream render`.
pub fn run(_args: RenderArgs) -> anyhow::Result<()> {
    anyhow::bail!("render is not written yet")
}
