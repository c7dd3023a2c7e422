//! The brainsad binary: parse the command line, run it, own the exit code, from the error's
//! kind (`brainsad::error::Kind`): 0 ok, 1 runs or the command failed (a data, tool or model
//! error), 2 a usage or spec error (as clap's own), 130 interrupted; output to a
//! closed pipe (`brainsad plan spec.yaml | head`) ends the process with 0.

use clap::Parser;

/// A panic from printing to a closed pipe is a reader that stopped reading, not a failure.
fn exit_quietly_on_closed_pipe() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let message = info
            .payload()
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| info.payload().downcast_ref::<&str>().copied())
            .unwrap_or("");
        if message.contains("failed printing to std") && message.contains("Broken pipe") {
            std::process::exit(0);
        }
        default(info)
    }));
}

fn main() {
    exit_quietly_on_closed_pipe();
    let cli = brainsad::cli::Cli::parse();
    if let Err(e) = brainsad::cli::run(cli) {
        if e.kind() == brainsad::error::Kind::Interrupted {
            eprintln!("brainsad: interrupted; completed runs are kept, run the same command again to go on");
        } else {
            eprintln!("brainsad: error: {e}");
        }
        std::process::exit(e.exit_code());
    }
}
