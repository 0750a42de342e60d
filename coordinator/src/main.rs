//! `coordinator`: parses the command line, sets up logging and hands off to
//! the library (`render`, `compare`).

use clap::Parser;
use coordinator::cli::{Cli, Command};

fn main() -> std::process::ExitCode {
    worker::console::exit_on_panic();
    let cli = Cli::parse();
    let quiet = match &cli.command {
        Command::Render(a) => a.quiet,
        Command::Sweep(a) => a.quiet,
        _ => false,
    };
    worker::init_logging(quiet);
    let result = match cli.command {
        Command::Render(args) => render(&args),
        Command::Compare(args) => coordinator::metrics::compare_files(&args.a, &args.b, args.max_relmse).map(|line| {
            worker::console::out(&line);
        }),
        Command::Sweep(args) => coordinator::sweep::run(&args).map(|rows| {
            worker::console::out(&format!("swept {} renders -> {}", rows.len(), args.output.display()));
        }),
        Command::Montage(args) => coordinator::sweep::montage(&args.output, &args.inputs, args.per_row),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            worker::console::err(&format!("error: {e:#}"));
            if e.downcast_ref::<coordinator::distributed::Interrupted>().is_some() {
                // the shell's convention for "stopped by a signal"
                return std::process::ExitCode::from(130);
            }
            std::process::ExitCode::FAILURE
        }
    }
}

fn render(args: &coordinator::cli::RenderArgs) -> anyhow::Result<()> {
    let cfg = args.config()?;
    let report = if cfg.direct {
        coordinator::render::run_local(&cfg)?
    } else {
        coordinator::distributed::run_distributed(&cfg)?.render
    };
    worker::console::out(&coordinator::report::summary_line(&report));
    Ok(())
}
