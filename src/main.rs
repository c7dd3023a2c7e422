//! The brainsad binary: parse the command line, run it, own the exit code.

use clap::Parser;

fn main() {
    let cli = brainsad::cli::Cli::parse();
    match brainsad::cli::run(cli) {
        Ok(()) => {}
        Err(brainsad::Error::Interrupted) => {
            eprintln!("brainsad: interrupted; completed runs are kept, run the same command again to go on");
            std::process::exit(130);
        }
        Err(e) => {
            eprintln!("brainsad: error: {e}");
            std::process::exit(e.exit_code());
        }
    }
}
