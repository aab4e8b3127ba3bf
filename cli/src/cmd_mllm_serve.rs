//! `lilac mllm-serve`: the chat-completions test server answering from a set's ground truth, with
//! injectable faults (`lilac_core::mllm::test_server`), to demo and test the MLLM loop offline.

use std::path::PathBuf;

use clap::Args;
use lilac_core::mllm::config::CoordConvention;
use lilac_core::mllm::test_server::{FaultSpec, ServerOptions, TestServer};

#[derive(Args)]
pub struct MllmServeArgs {
    /// Robot Flow set whose episodes it answers.
    #[arg(long)]
    data: PathBuf,
    /// Address to listen on (port 0: any free port; the chosen URL is printed).
    #[arg(long, default_value = "127.0.0.1:0")]
    addr: String,
    /// Added to every answer, milliseconds.
    #[arg(long, default_value_t = 0)]
    latency_ms: u64,
    /// Faults to inject, comma-separated: KIND (always), KIND:P (probability), KIND*N (first N
    /// requests), rate:P (any kind), seed:N, slow_ms:N, retry_after:S. Kinds: slow, rate_limit
    /// (429), server_error (500), drop, truncate, malformed, prose, off_image, empty.
    #[arg(long, default_value = "")]
    faults: FaultSpec,
    /// Coordinate convention of the answers: pixels, normalized or normalized_1000.
    #[arg(long, default_value = "pixels")]
    coords: CoordConvention,
}

pub fn run(a: MllmServeArgs) -> anyhow::Result<()> {
    let server = TestServer::start(
        &a.data,
        &a.addr,
        ServerOptions {
            latency_ms: a.latency_ms,
            faults: a.faults,
            coords: a.coords,
        },
    )?;
    println!(
        "serving {} episodes at {} (stats: http://{}/stats)",
        server.episodes(),
        server.url(),
        server.addr()
    );
    server.wait();
    Ok(())
}
