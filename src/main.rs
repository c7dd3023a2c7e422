//! The brainsad binary: parse the command line, run it, own the exit code.

use clap::Parser;

fn main() {
    let cli = brainsad::cli::Cli::parse();
    if let Err(e) = brainsad::cli::run(cli) {
        eprintln!("brainsad: error: {e}");
        std::process::exit(1);
    }
}
