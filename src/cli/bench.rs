//! `raystream bench`: the assembly-policy benchmark (see `raystream::bench`), writing a report folder.

use std::path::PathBuf;

use raystream::bench::{self, BenchScene, BenchSettings, Machine, Mode};
use raystream::generate::PacketShape;
use raystream::scene::{default_scene, load_scene};

/// Arguments of `raystream bench`.
#[derive(clap::Args)]
pub struct BenchArgs {
    /// Report folder (created if missing).
    #[arg(long, default_value = "bench-report")]
    out: PathBuf,
    /// Folder of scene files to sweep; scenes whose meshes are missing (e.g. ../shared) are skipped with a note.
    #[arg(long, default_value = "scenes")]
    scenes: PathBuf,
    /// Image width (height keeps each scene's aspect ratio).
    #[arg(long, default_value_t = 256)]
    width: u32,
    /// Timed repetitions per configuration (medians are reported).
    #[arg(long, default_value_t = 3)]
    reps: usize,
    /// Worker threads (default 1: the paper's figures are per core; 0 uses every core).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Smoke run: the embedded scene only, tiny images, one repetition (well under a minute).
    #[arg(long)]
    quick: bool,
}

/// Runs `raystream bench`.
pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    let mut notes = Vec::new();
    let mut scenes = Vec::new();
    if args.quick {
        scenes.push(BenchScene { name: "default".into(), scene: default_scene() });
    } else {
        let mut files: Vec<PathBuf> = match std::fs::read_dir(&args.scenes) {
            Ok(dir) => dir
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e == "toml"))
                .collect(),
            Err(e) => {
                notes.push(format!("cannot read {}: {e}; benchmarking the embedded scene", args.scenes.display()));
                Vec::new()
            }
        };
        files.sort();
        for path in files {
            let name = path.file_stem().map_or("?".into(), |s| s.to_string_lossy().into_owned());
            match load_scene(&path) {
                Ok(scene) => scenes.push(BenchScene { name, scene }),
                Err(e) => {
                    eprintln!("skipping {}: {e}", path.display());
                    notes.push(format!("skipped {name}: {e}"));
                }
            }
        }
        if scenes.is_empty() {
            scenes.push(BenchScene { name: "default".into(), scene: default_scene() });
        }
    }
    let settings = BenchSettings {
        width: if args.quick { args.width.min(32) } else { args.width },
        reps: if args.quick { 1 } else { args.reps.max(1) },
        threads: args.threads,
        packets: PacketShape::SQUARES.to_vec(),
        modes: vec![Mode::Rcs, Mode::Wrt],
        quick: args.quick,
    };
    let machine = Machine::detect();
    eprintln!("bench on {} ({} cores), commit {}", machine.cpu, machine.cores, machine.commit);
    let ms = bench::run(&scenes, &settings, &mut |line| eprintln!("{line}"))?;
    let files = bench::write_report(&args.out, &machine, &settings, &notes, &ms)?;
    for f in files {
        println!("{}", f.display());
    }
    Ok(())
}
