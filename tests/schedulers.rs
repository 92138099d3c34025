//! Split renders through real schedulers: the OpenJD templates in `jobs/openjd/` run by the real `openjd` CLI
//! (openjd-cli from PyPI), and the Slurm job array of `jobs/slurm/` on a real single-node Slurm. Each merged
//! image must be the very file a single `raystream render` writes, also after a task is killed and retried.
//!
//! These tests need the tools, so they are built only with the `tools` feature (`.ci/run` installs the tools and
//! runs `cargo test --features tools`); with it, a missing tool fails the test, saying how to install it. `openjd`
//! is looked up on PATH or as `$RAYSTREAM_OPENJD`, else in `target/openjd-venv`, where `jobs/openjd/install.sh`
//! installs it.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::time::{Duration, Instant};

const RAYSTREAM: &str = env!("CARGO_BIN_EXE_raystream");
const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The default scene at a size whose parts take a few tenths of a second each: long enough to be killed mid-way.
const RENDER: [&str; 6] = ["--width", "240", "--height", "180", "--spp", "16"];

fn openjd() -> PathBuf {
    // Where jobs/openjd/install.sh puts it, when not named otherwise.
    let installed = PathBuf::from(format!("{ROOT}/target/openjd-venv/bin/openjd"));
    if std::env::var_os("RAYSTREAM_OPENJD").is_none() && installed.is_file() {
        return installed;
    }
    common::required_tool(
        "openjd",
        "python3 -m venv VENV && VENV/bin/pip install openjd-cli, then RAYSTREAM_OPENJD=VENV/bin/openjd \
         (or run jobs/openjd/install.sh, which prints that line)",
    )
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// The reference: the scene rendered in one go, on this machine.
fn single_render(dir: &Path) -> Vec<u8> {
    let path = dir.join("single.exr");
    let scene = format!("{ROOT}/scenes/whitted.toml");
    let out = Command::new(RAYSTREAM).args(["render", &scene, "-q", "-o", p(&path)]).args(RENDER).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    std::fs::read(path).unwrap()
}

/// `openjd run TEMPLATE` with the job parameters of a split of `scenes/whitted.toml` into `parts` parts in
/// `out`, plus `extra` arguments.
fn openjd_run(openjd: &Path, template: &str, out: &Path, parts: u32, split: &str, extra: &[&str]) -> Command {
    let mut command = Command::new(openjd);
    command
        .arg("run")
        .arg(format!("{ROOT}/jobs/openjd/{template}"))
        .args(["-p", &format!("Scene={ROOT}/scenes/whitted.toml")])
        .args(["-p", &format!("OutDir={}", p(out))])
        .args(["-p", &format!("Parts={parts}")])
        .args(["-p", &format!("Split={split}")])
        .args(["-p", &format!("RenderOptions={}", RENDER.join(" "))])
        .args(["-p", &format!("RaystreamExe={RAYSTREAM}")])
        .args(extra);
    command
}

fn succeeded(output: &Output, what: &str) {
    assert!(
        output.status.success(),
        "{what} failed:\n{}\n{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
}

#[test]
fn openjd_templates_check() {
    let openjd = openjd();
    for template in ["render.yaml", "render-chunked.yaml"] {
        let out = Command::new(&openjd).arg("check").arg(format!("{ROOT}/jobs/openjd/{template}")).output().unwrap();
        succeeded(&out, &format!("openjd check {template}"));
    }
}

#[test]
fn openjd_split_by_tiles_with_a_killed_task_merges_to_the_single_render() {
    let openjd = openjd();
    let dir = common::temp_dir("schedulers", "openjd-kill");
    let single = single_render(&dir);
    let out = dir.join("out");
    // The whole job; kill the render of part 3 while it runs. The OpenJD CLI then stops the job, as a farm marks
    // the task failed.
    let log = std::fs::File::create(dir.join("openjd.log")).unwrap();
    let mut job = openjd_run(&openjd, "render.yaml", &out, 4, "tiles", &[]).stdout(log).spawn().unwrap();
    let victim = out.join("part-3.exr");
    let pid = wait_for_render_writing(&job, &victim);
    kill(pid);
    let status = job.wait().unwrap();
    assert!(!status.success(), "the job goes on after its task was killed");
    assert!(!victim.exists(), "a killed task leaves no part behind");
    assert!(out.join("part-2.exr").exists() && !out.join("image.exr").exists());
    // The retry a farm makes: the tasks that did not complete, then the merge.
    let rerun = openjd_run(&openjd, "render.yaml", &out, 4, "tiles", &["--step", "Render"])
        .args(["--tasks", r#"[{"Part":3},{"Part":4}]"#])
        .output()
        .unwrap();
    succeeded(&rerun, "the retry of parts 3 and 4");
    let merge = openjd_run(&openjd, "render.yaml", &out, 4, "tiles", &["--step", "Merge"]).output().unwrap();
    succeeded(&merge, "the merge");
    assert!(std::fs::read(out.join("image.exr")).unwrap() == single, "merged image differs from the single render");
}

#[test]
fn openjd_split_by_samples_and_chunked_tasks_merge_to_the_single_render() {
    let openjd = openjd();
    let dir = common::temp_dir("schedulers", "openjd");
    let single = single_render(&dir);
    let out = dir.join("samples");
    let run = openjd_run(&openjd, "render.yaml", &out, 5, "samples", &[]).output().unwrap();
    succeeded(&run, "openjd run render.yaml");
    assert!(std::fs::read(out.join("image.exr")).unwrap() == single, "samples split differs from the single render");
    // Chunked: 8 parts, 3 per task, each task one raystream run writing one part file for its chunk.
    let out = dir.join("chunked");
    let run =
        openjd_run(&openjd, "render-chunked.yaml", &out, 8, "samples", &["-p", "PartsPerTask=3"]).output().unwrap();
    succeeded(&run, "openjd run render-chunked.yaml");
    assert!(std::fs::read(out.join("image.exr")).unwrap() == single, "chunked split differs from the single render");
    let mut parts: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("part-"))
        .collect();
    parts.sort();
    assert!(parts.len() < 8 && parts.iter().any(|n| n.matches('-').count() == 2), "tasks took chunks: {parts:?}");
}

/// Waits (up to two minutes) until a raystream descended from `job` renders to `output`, and returns its pid.
fn wait_for_render_writing(job: &Child, output: &Path) -> u32 {
    let deadline = Instant::now() + Duration::from_secs(120);
    let wanted = output.to_str().unwrap();
    while Instant::now() < deadline {
        for entry in std::fs::read_dir("/proc").unwrap().flatten() {
            let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else { continue };
            let Ok(cmdline) = std::fs::read(format!("/proc/{pid}/cmdline")) else { continue };
            let args: Vec<&[u8]> = cmdline.split(|&b| b == 0).collect();
            let is_render =
                args.first().is_some_and(|a| a.ends_with(b"raystream")) && args.contains(&wanted.as_bytes());
            if is_render && descends_from(pid, job.id()) {
                return pid;
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    panic!("no raystream process rendering {wanted} appeared");
}

/// True when `ancestor` is `pid`'s parent, grandparent, ...: only our own job's processes are ever killed.
fn descends_from(mut pid: u32, ancestor: u32) -> bool {
    while pid > 1 {
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else { return false };
        // The fields after the command name (which is in parentheses and may hold spaces): state, then ppid.
        let Some(ppid) = stat.rsplit_once(')').and_then(|(_, rest)| rest.split_whitespace().nth(1)) else {
            return false;
        };
        pid = ppid.parse().unwrap_or(0);
        if pid == ancestor {
            return true;
        }
    }
    false
}

fn kill(pid: u32) {
    let status = Command::new("kill").args(["-9", &pid.to_string()]).status().unwrap();
    assert!(status.success(), "kill -9 {pid}");
}

#[test]
fn slurm_job_array_with_a_killed_task_merges_to_the_single_render() {
    let install =
        "Debian's slurmctld, slurmd and munge: sudo jobs/slurm/local-cluster.sh install (check.sh starts them)";
    common::required_tool("sbatch", install);
    // check.sh brings up the single-node cluster when none runs (and stops it after), renders the reference,
    // runs an 8-part array with part 3 killed mid-render and retried, then a 4-part tile split, comparing bytes.
    let out = Command::new(format!("{ROOT}/jobs/slurm/check.sh")).arg(RAYSTREAM).output().unwrap();
    succeeded(&out, "jobs/slurm/check.sh");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("part 3 FAILED: "), "part 3 was retried:\n{stdout}");
    assert!(stdout.contains("check.sh: both splits identical to the single render"), "{stdout}");
}
