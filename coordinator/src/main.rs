//! `coordinator`: parses the command line, sets up logging and hands off to
//! the library (`render`, `compare`).

use clap::Parser;
use coordinator::cli::{Cli, Command};

fn main() -> std::process::ExitCode {
    worker::init_logging();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(args) if args.direct => coordinator::render::run_local(&args).map(|r| {
            println!("{}", coordinator::render::summary_line(&r));
        }),
        Command::Render(args) => coordinator::distributed::run_distributed(&args).map(|r| {
            println!("{}", coordinator::render::summary_line(&r.render));
        }),
        Command::Compare(args) => compare(&args),
        Command::Sweep(args) => coordinator::sweep::run(&args).map(|rows| {
            println!("swept {} renders -> {}", rows.len(), args.output.display());
        }),
        Command::Montage(args) => coordinator::sweep::montage(&args.output, &args.inputs, args.per_row),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn compare(args: &coordinator::cli::CompareArgs) -> anyhow::Result<()> {
    let (a, _) = coordinator::output::read_exr(&args.a)?;
    let (b, _) = coordinator::output::read_exr(&args.b)?;
    let m = coordinator::metrics::compare(&a, &b).map_err(anyhow::Error::msg)?;
    println!(
        "relMSE {:.6e} (eps {})  RMSE {:.6e}  MAE {:.6e}  mean A/B {:.5} {:.5} {:.5}  stuck-black {}",
        m.relmse,
        coordinator::metrics::RELMSE_EPSILON,
        m.rmse,
        m.mae,
        m.mean_ratio[0],
        m.mean_ratio[1],
        m.mean_ratio[2],
        m.stuck_black
    );
    if let Some(max) = args.max_relmse {
        if !(m.relmse <= max) {
            anyhow::bail!("relMSE {:.6e} exceeds --max-relmse {max}", m.relmse);
        }
    }
    Ok(())
}
