//! Subcommands, one module each, and the argument handling they share.

pub mod accuracy;
pub mod bench;
pub mod render;
pub mod trace;

/// The most worker threads any subcommand starts: the machine's available parallelism (hardware threads, or
/// fewer where a CPU quota or affinity mask says so).
///
/// Rendering and tracing are CPU-bound with no waiting on I/O, so threads beyond the hardware threads cannot run at
/// the same time; they only add pool start-up and scheduling (10,000 threads made a 0.35 s render take over 45 s).
/// The image and the answers are identical whatever the thread count, so the cap loses nothing.
pub(crate) fn thread_cap() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// The worker threads to start for a `--threads` value (0: one per core), and the warning to show when the value
/// was capped at [`thread_cap`].
pub(crate) fn capped_threads(requested: usize) -> (usize, Option<String>) {
    threads_within(requested, thread_cap())
}

/// [`capped_threads`] against a given cap, so the rule is testable on any machine.
fn threads_within(requested: usize, cap: usize) -> (usize, Option<String>) {
    let cap = cap.max(1);
    match requested {
        0 => (cap, None),
        n if n > cap => {
            (cap, Some(format!("--threads {n} is more than the {cap} hardware threads of this machine; using {cap}")))
        }
        n => (n, None),
    }
}

/// The worker threads to start for a `--threads` value (0: one per core), capped at the machine's hardware threads
/// ([`thread_cap`]) with a one-line warning on stderr when the request was larger. Every subcommand's `--threads`
/// goes through here, so the number it reports and records is the number it uses.
pub(crate) fn resolve_threads(requested: usize) -> usize {
    let (threads, warning) = capped_threads(requested);
    if let Some(warning) = warning {
        eprintln!("warning: {warning}");
    }
    threads
}

/// A clap value parser for counts that must be at least 1 (repetitions, image sizes): `0` is refused while the
/// arguments are parsed, with "must be at least 1" after the flag's name.
pub(crate) fn at_least_one<T>(text: &str) -> Result<T, String>
where
    T: std::str::FromStr + PartialOrd + From<u8>,
    T::Err: std::fmt::Display,
{
    let value: T = text.trim().parse().map_err(|e: T::Err| e.to_string())?;
    if value < T::from(1) {
        return Err("must be at least 1".into());
    }
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_means_every_core_and_large_requests_are_capped() {
        assert_eq!(threads_within(0, 8), (8, None));
        assert_eq!(threads_within(3, 8), (3, None));
        assert_eq!(threads_within(8, 8), (8, None));
        let (n, warning) = threads_within(10_000, 8);
        assert_eq!(n, 8);
        assert_eq!(
            warning.as_deref(),
            Some("--threads 10000 is more than the 8 hardware threads of this machine; using 8")
        );
        // A machine that reports no parallelism still gets one thread.
        assert_eq!(threads_within(0, 0), (1, None));
    }

    #[test]
    fn counts_must_be_at_least_one() {
        assert_eq!(at_least_one::<usize>("3"), Ok(3));
        assert_eq!(at_least_one::<u32>("1"), Ok(1));
        assert_eq!(at_least_one::<usize>("0"), Err("must be at least 1".to_string()));
        assert!(at_least_one::<u32>("-1").is_err());
        assert!(at_least_one::<u32>("lots").is_err());
    }
}
