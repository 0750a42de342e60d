//! `worker`: joins a coordinator and renders the tiles it leases. Parses the
//! command line, sets up logging and hands off to `worker::net::session::run`.
//!
//! Exit codes: 0 the job is done (or SIGINT/SIGTERM: leases handed back),
//! 1 an error, 2 refused by the coordinator (token, version, sampler),
//! 3 the coordinator could not be reached within `--give-up-after` (on a
//! farm: the render has ended, or has not started).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use worker::net::session::{run, SessionConfig, SessionError};
use worker::net::token::resolve_token;

#[derive(Parser, Debug)]
#[command(name = "worker", version, about = "Render tiles for an entropy-tree coordinator")]
struct Cli {
    /// The coordinator: http://HOST:PORT, or https://HOST:PORT with TLS.
    #[arg(long)]
    coordinator: String,
    /// Render threads (0 = every core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Shared token [default: $ENTROPY_TREE_TOKEN].
    #[arg(long, conflicts_with = "token_file")]
    token: Option<String>,
    /// File whose first line is the shared token.
    #[arg(long)]
    token_file: Option<PathBuf>,
    /// PEM file of the CA that signed the coordinator's TLS certificate [default: the system's trusted roots].
    #[arg(long)]
    tls_ca: Option<PathBuf>,
    /// Verify the coordinator's certificate for this name instead of the URL's host.
    #[arg(long)]
    tls_domain: Option<String>,
    /// After a job, wait (with backoff) for the next one instead of exiting.
    #[arg(long)]
    stay: bool,
    /// Name shown in the coordinator's report [default: worker-<pid>].
    #[arg(long)]
    name: Option<String>,
    /// Scene cache directory [default: $XDG_CACHE_HOME/entropy-tree or ~/.cache/entropy-tree].
    #[arg(long)]
    cache_dir: Option<PathBuf>,
    /// Give up after the coordinator has been unreachable this many seconds (without --stay).
    #[arg(long, default_value_t = 60)]
    give_up_after: u64,
    /// Leave the cores idle while no work is leased instead of tracing
    /// adaptive's likely pass ahead at idle priority (images are the same
    /// either way; for measuring what tracing ahead saves).
    #[arg(long)]
    no_trace_ahead: bool,
}

fn main() -> ExitCode {
    worker::console::exit_on_panic();
    let cli = Cli::parse();
    worker::init_logging(false);
    match start(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            worker::console::err(&format!("error: {e:#}"));
            match e.downcast_ref::<SessionError>() {
                Some(SessionError::Refused(_)) => ExitCode::from(2),
                Some(SessionError::Unreachable { .. }) => ExitCode::from(3),
                _ => ExitCode::FAILURE,
            }
        }
    }
}

fn start(cli: Cli) -> anyhow::Result<()> {
    let token = resolve_token(cli.token.as_deref(), cli.token_file.as_deref()).map_err(anyhow::Error::msg)?;
    let cache_dir = cli.cache_dir.or_else(|| {
        std::env::var_os("XDG_CACHE_HOME")
            .map(PathBuf::from)
            .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
            .map(|d| d.join("entropy-tree"))
    });
    let cfg = SessionConfig {
        coordinator: cli.coordinator,
        threads: cli.threads,
        token,
        name: cli.name.unwrap_or_else(|| format!("worker-{}", std::process::id())),
        stay: cli.stay,
        cache_dir,
        tls_ca: cli.tls_ca,
        tls_domain: cli.tls_domain,
        give_up_after: Duration::from_secs(cli.give_up_after),
        trace_ahead: !cli.no_trace_ahead,
        trace_ahead_anywhere: true,
        handed: None,
    };
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    // SIGINT or SIGTERM: hand the leases in flight back and exit 0
    let summary = rt.block_on(run(cfg, worker::net::shutdown_signal()))?;
    tracing::info!(jobs = summary.jobs, submitted = summary.submitted, accepted = summary.accepted, "worker finished");
    Ok(())
}
