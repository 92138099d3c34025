//! The `raystream` command line: `render` and `trace`.

mod cli;
mod report;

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
