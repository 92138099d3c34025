//! The machine and build a report was made on: CPU model, cores, git commit, build profile and SIMD features.
//!
//! Reports only: this runs `git` and reads `/proc/cpuinfo`, which the library never does.

use serde::Serialize;

/// The machine and build a report was made on.
#[derive(Clone, Debug, Serialize)]
pub struct Machine {
    /// CPU model, from `/proc/cpuinfo` ("unknown" elsewhere).
    pub cpu: String,
    /// Logical cores the process may use.
    pub cores: usize,
    /// `git rev-parse HEAD` of the working directory, `-dirty` appended when the tree has changes; "unknown"
    /// without git.
    pub commit: String,
    /// `release` or `debug` (from `debug_assertions`).
    pub profile: &'static str,
    /// SIMD target features the binary was compiled for (set by `-C target-cpu=native`, for instance).
    pub target_features: Vec<&'static str>,
    /// `RUSTFLAGS` seen when the crate was compiled, if cargo passed it on; usually not, hence the features.
    pub rustflags: Option<&'static str>,
}

impl Machine {
    /// Reads the CPU model, core count and commit (of the working directory's repository), and the compiled-in
    /// build flags.
    pub fn detect() -> Machine {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|t| {
                t.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split(':').nth(1))
                    .map(|s| s.trim().to_string())
            })
            .unwrap_or_else(|| "unknown".into());
        let git = |args: &[&str]| {
            std::process::Command::new("git")
                .args(args)
                .output()
                .ok()
                .filter(|o| o.status.success())
                .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        };
        let commit = match git(&["rev-parse", "HEAD"]) {
            Some(c) => match git(&["status", "--porcelain", "--untracked-files=no"]) {
                Some(s) if !s.is_empty() => format!("{c}-dirty"),
                _ => c,
            },
            None => "unknown".into(),
        };
        let mut target_features = Vec::new();
        macro_rules! feature {
            ($($f:literal),*) => {$( if cfg!(target_feature = $f) { target_features.push($f); } )*};
        }
        feature!("sse2", "sse4.1", "sse4.2", "avx", "avx2", "fma", "bmi2", "avx512f", "avx512vl");
        Machine {
            cpu,
            cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
            commit,
            profile: if cfg!(debug_assertions) { "debug" } else { "release" },
            target_features,
            rustflags: option_env!("RUSTFLAGS"),
        }
    }
}
