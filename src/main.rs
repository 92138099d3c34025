//! The `raystream` command line: `render` (an image from a scene), `trace` (answers for a ray file, to compare with
//! another engine), `bench` (the assembly-policy benchmark) and `accuracy` (what each accuracy knob costs).
//!
//! Exit status: 0 on success, 1 when the work fails (a bad file, a setting out of range), 2 when the arguments
//! cannot be parsed. Either way the error is one line on stderr, and no partial output file is left.

mod cli;

use clap::{Parser, Subcommand};

/// A data-oriented ray-stream renderer (Whitted ray tracing through staged queues).
#[derive(Parser)]
#[command(name = "raystream", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene (the embedded default scene when none is given).
    Render(cli::render::RenderArgs),
    /// Trace an externally given ray set through raystream's BVH and write the answers.
    Trace(cli::trace::TraceArgs),
    /// Measure what each accuracy knob costs in time against the error it removes (CSV and SVG plots).
    Accuracy(cli::accuracy::AccuracyArgs),
    /// Benchmark the assembly policies over packet sizes, scenes and modes; write a report folder.
    Bench(cli::bench::BenchArgs),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(args) => cli::render::run(args),
        Command::Trace(args) => cli::trace::run(args),
        Command::Accuracy(args) => cli::accuracy::run(args),
        Command::Bench(args) => cli::bench::run(args),
    };
    if let Err(err) = result {
        eprintln!("error: {err}");
        std::process::exit(1);
    }
}
