//! The `raystream` command line: `render` (an image from a scene), `trace` (answers for a ray file, to compare with
//! another engine), `bench` (the assembly-policy benchmark), `accuracy` (what each accuracy knob costs) and `merge`
//! (the parts of a split render into the image).
//!
//! Exit status: 0 on success, 1 when the work fails (a bad file, a setting out of range), 2 when the arguments
//! cannot be parsed. Either way the error is one line on stderr, and no partial output file is left.

mod cli;
mod report;

use clap::{Parser, Subcommand};

/// A data-oriented ray-stream renderer (Whitted ray tracing through staged queues).
#[derive(Parser)]
#[command(
    name = "raystream",
    version,
    about,
    after_help = "Exit status: 0 on success, 1 when the work fails (a bad file or setting), 2 when the arguments do \
                  not parse."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

// Each subcommand's synopsis names every option, as README.md's does (`tests/cli.rs` checks both against the
// options clap knows). Continuation lines line up under the first argument after "Usage: raystream NAME ".
#[derive(Subcommand)]
enum Command {
    /// Render a scene (the embedded default scene when none is given).
    #[command(override_usage = "raystream render [SCENE] [-o FILE] [--width W] [--height H] [--spp N] [--packet WxH]
                        [--sampler sobol|stratified|independent] [--layout pixels|samples] [--policy ray-type|runs|single]
                        [--kernel single|wide|packet|wide-packet|hybrid|auto] [--isa scalar|sse4.1|avx2|avx512|auto]
                        [--threads N] [--stats FILE] [--count] [-v | -q] [--crop x0,y0,x1,y1]... [--samples A..B]...
                        [--part I/N]... [--split samples|tiles] [--bvh-quality fast|medium|high] [--frames A..B]")]
    Render(cli::render::RenderArgs),
    /// Trace an externally given ray set through raystream's BVH and write the answers.
    #[command(
        override_usage = "raystream trace SCENE --rays FILE --hits FILE [--occluded] [--kernel single|wide|packet|wide-packet|hybrid|auto]
                       [--isa scalar|sse4.1|avx2|avx512|auto] [--packet N] [--threads N] [--repeat N] [--counters]
                       [--bvh-quality fast|medium|high]"
    )]
    Trace(cli::trace::TraceArgs),
    /// Measure what each accuracy knob costs in time against the error it removes (CSV and SVG plots).
    #[command(
        override_usage = "raystream accuracy [SCENES]... [--out OUT] [--quick] [--width WIDTH] [--height HEIGHT]
                          [--reference-spp REFERENCE_SPP] [--repeats REPEATS] [--threads THREADS]"
    )]
    Accuracy(cli::accuracy::AccuracyArgs),
    /// Benchmark the assembly policies over packet sizes, scenes and modes (or, with --drt, distribution ray
    /// tracing); write a report folder.
    #[command(override_usage = "raystream bench [--out OUT] [--scenes SCENES] [--width WIDTH] [--reps REPS] \
                                [--threads THREADS] [--kernel single|wide|packet|wide-packet|hybrid|auto] \
                                [--single-kernel single|wide|packet|wide-packet|hybrid|auto] \
                                [--isa scalar|sse4.1|avx2|avx512|auto] [--clock wall|cpu] [--quick] [--drt] \
                                [--sampler sobol|stratified|independent] [--bvh-quality fast|medium|high] \
                                [--camera-path SCENE] [--path-frames N] [--shutter-sweep SCENE] \
                                [--render-vs-trace [SCENE]]")]
    Bench(cli::bench::BenchArgs),
    /// Merge the part files of a split render (render --crop/--samples/--part) into the image, exactly.
    #[command(override_usage = "raystream merge PARTS... -o FILE [--partial] [-q] [--frames A..B]")]
    Merge(cli::merge::MergeArgs),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(args) => cli::render::run(args),
        Command::Trace(args) => cli::trace::run(args),
        Command::Accuracy(args) => cli::accuracy::run(args),
        Command::Bench(args) => cli::bench::run(args),
        Command::Merge(args) => cli::merge::run(args),
    };
    if let Err(err) = result {
        eprintln!("error: {err}");
        std::process::exit(1);
    }
}
