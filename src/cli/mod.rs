//! Subcommands, one module each, and the argument handling they share.

/// `println!` that does not panic when standard output is closed (`raystream render | head -1`). What goes to
/// standard output is a report on the run, whose results are its files, so a reader that stopped early loses
/// nothing.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout().lock(), $($arg)*);
    }};
}

pub mod accuracy;
pub mod bench;
pub mod frames;
pub mod merge;
pub mod part;
pub mod render;
pub mod trace;

use std::path::{Path, PathBuf};

/// Parses a count that must be at least 1 (`--repeat`, `--reps`, `--repeats`), so that 0 is refused at argument
/// parsing with the same message for every subcommand: `invalid value '0' for '--repeat <N>': must be at least 1`.
pub(crate) fn at_least_one<T>(s: &str) -> Result<T, String>
where
    T: std::str::FromStr + PartialOrd + From<u8>,
    T::Err: std::fmt::Display,
{
    let n: T = s.trim().parse().map_err(|e| format!("{e}"))?;
    if n < T::from(1) {
        return Err("must be at least 1".into());
    }
    Ok(n)
}

/// Parses `--bvh-quality`: a [`raystream::bvh::BuildQuality`] by name.
pub(crate) fn parse_quality(s: &str) -> Result<raystream::bvh::BuildQuality, String> {
    raystream::bvh::BuildQuality::from_name(s.trim()).ok_or_else(|| "must be fast, medium or high".to_string())
}

/// A parser for a `u32` in `1..=max`, for options whose upper limit is the library's (image sides, spp).
pub(crate) fn u32_in_1_to(max: u32) -> impl Fn(&str) -> Result<u32, String> + Clone + Send + Sync + 'static {
    move |s| {
        let n: u32 = s.trim().parse().map_err(|e| format!("{e}"))?;
        if (1..=max).contains(&n) {
            Ok(n)
        } else {
            Err(format!("must be 1..={max}"))
        }
    }
}

/// Where `path` leads: the canonical path of an existing file (symbolic links, `.` and `..` resolved), or for a
/// file not yet written, its canonical folder joined with its name.
fn resolved(path: &Path) -> Option<PathBuf> {
    if let Ok(p) = std::fs::canonicalize(path) {
        return Some(p);
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    Some(std::fs::canonicalize(dir).ok()?.join(path.file_name()?))
}

/// True when `a` and `b` name the same file, however they are spelt: through symbolic links, `./` or `..`
/// forms, or (on Unix) hard links.
pub(crate) fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if let (Ok(ma), Ok(mb)) = (std::fs::metadata(a), std::fs::metadata(b)) {
            return ma.dev() == mb.dev() && ma.ino() == mb.ino();
        }
    }
    matches!((resolved(a), resolved(b)), (Some(ra), Some(rb)) if ra == rb)
}

/// Refuses, before any work, an output that names the same file as another file of the run (an input it would
/// destroy, or another output it would clobber): `what` names the output's option (`--hits`), and `others` pairs
/// each other file's option with its path.
pub(crate) fn refuse_same_file(what: &str, output: &Path, others: &[(&str, &Path)]) -> anyhow::Result<()> {
    for (name, other) in others {
        if same_file(output, other) {
            anyhow::bail!("{}: {what} and {name} name the same file", output.display());
        }
    }
    Ok(())
}

/// `1 thread`, `2 threads`: for the summaries.
pub(crate) fn threads_label(n: usize) -> String {
    format!("{n} thread{}", if n == 1 { "" } else { "s" })
}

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_must_be_at_least_one() {
        assert_eq!(at_least_one::<u32>("3"), Ok(3));
        assert_eq!(at_least_one::<usize>("0"), Err("must be at least 1".to_string()));
        assert_eq!(at_least_one::<u32>("-1"), Err("invalid digit found in string".to_string()));
        assert_eq!(u32_in_1_to(16)("16"), Ok(16));
        assert_eq!(u32_in_1_to(16)("17"), Err("must be 1..=16".to_string()));
        assert_eq!(u32_in_1_to(16)("0"), Err("must be 1..=16".to_string()));
    }

    #[test]
    fn the_same_file_however_it_is_spelt() {
        let dir = std::env::temp_dir().join(format!("raystream-cli-same-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("sub")).unwrap();
        let file = dir.join("rays.bin");
        std::fs::write(&file, b"").unwrap();
        assert!(same_file(&file, &dir.join("sub/../rays.bin")));
        assert!(same_file(&file, &dir.join("./rays.bin")));
        let link = dir.join("link.bin");
        let _ = std::fs::remove_file(&link);
        #[cfg(unix)]
        {
            std::os::unix::fs::symlink(&file, &link).unwrap();
            assert!(same_file(&link, &file));
        }
        // A file not written yet is compared by its folder and name.
        assert!(same_file(&dir.join("new.bin"), &dir.join("sub/../new.bin")));
        assert!(!same_file(&dir.join("new.bin"), &file));
        std::fs::remove_dir_all(&dir).unwrap();
    }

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
}

/// `--isa`: a SIMD path, or `auto` (`None`: `RAYSTREAM_ISA` when set, else the widest the CPU has).
#[derive(Clone, Copy, Debug)]
pub(crate) struct IsaChoice(Option<raystream::simd::Isa>);

impl IsaChoice {
    /// The path chosen, checked against this CPU (and `RAYSTREAM_ISA` for `auto`): call it before loading
    /// anything, so a path the CPU lacks costs nothing to refuse.
    pub(crate) fn arch(self) -> raystream::Result<raystream::simd::Arch> {
        match self.0 {
            Some(isa) => raystream::simd::Arch::require(isa),
            None => raystream::simd::Arch::from_env(),
        }
    }
}

/// Parses `--isa`: a path name ([`raystream::simd::Isa`]'s) or `auto`.
pub(crate) fn parse_isa(s: &str) -> Result<IsaChoice, String> {
    if s.eq_ignore_ascii_case("auto") {
        Ok(IsaChoice(None))
    } else {
        s.parse().map(|i| IsaChoice(Some(i))).map_err(|e: raystream::simd::ParseIsaError| e.to_string())
    }
}
