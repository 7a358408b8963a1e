//! `paul-bench-emu`: an emulated valve bench on a pseudo-terminal, for running
//! the gateway (`paul-valves --port <link>`) without hardware.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::Context as _;
use clap::Parser;
use nix::sys::signal::{signal, SigHandler, Signal};
use paul_emulator::{BenchOptions, EmulatedBench, RecordingPlant};
use paul_protocol::Limits;

/// An emulated PAUL valve bench behind a pseudo-terminal.
#[derive(Debug, Parser)]
#[command(name = "paul-bench-emu", version)]
struct Args {
    /// Stable symlink to the pty (what `valves.port` names), e.g. /tmp/paul-sim/bench.
    #[arg(long, value_name = "PATH")]
    link: Option<PathBuf>,
    /// Simulated seconds per real second.
    #[arg(long, default_value_t = 1.0)]
    time_scale: f64,
    /// Channels the bench drives.
    #[arg(long, default_value_t = 9)]
    channels: u8,
    /// A State report every this many simulated ms (0: only on request).
    #[arg(long, default_value_t = 100)]
    state_period_ms: u16,
    /// Fraction of bytes to corrupt in each direction (testing only).
    #[arg(long, default_value_t = 0.0)]
    corrupt: f64,
    /// Seed of the line noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Print the bench's state every this many real ms (0: never).
    #[arg(long, default_value_t = 0)]
    print_ms: u64,
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: std::ffi::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .try_init()
        .ok();
    let args = Args::parse();
    if let Some(dir) = args.link.as_ref().and_then(|l| l.parent()) {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir).with_context(|| {
                format!("cannot create the folder of --link: {}", dir.display())
            })?;
        }
    }
    let mut options = BenchOptions {
        link: args.link.clone(),
        time_scale: args.time_scale,
        corrupt_rate: args.corrupt,
        seed: args.seed,
        ..BenchOptions::default()
    };
    options.controller.channels = args.channels;
    options.controller.state_period_ms = args.state_period_ms;
    options.controller.limits = Limits::default();
    let plant = RecordingPlant::new(
        usize::from(args.channels),
        paul_protocol::paul::BLADDERS_PER_SEGMENT,
        paul_protocol::paul::DEFLATION_FACTOR,
    );
    let bench = EmulatedBench::start(options, plant).context("cannot start the emulated bench")?;
    for sig in [Signal::SIGINT, Signal::SIGTERM] {
        // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
        unsafe { signal(sig, SigHandler::Handler(on_signal)) }
            .context("cannot install the signal handlers")?;
    }
    let pty = bench.pty_path().unwrap_or_default();
    match bench.link() {
        Some(link) => println!(
            "paul-bench-emu: pty {} (link {})",
            pty.display(),
            link.display()
        ),
        None => println!("paul-bench-emu: pty {}", pty.display()),
    }
    let mut since_print = 0u64;
    while !STOP.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(20));
        since_print += 20;
        if args.print_ms > 0 && since_print >= args.print_ms {
            since_print = 0;
            let s = bench.snapshot();
            let fills: Vec<String> = s
                .state
                .channels
                .iter()
                .take(usize::from(args.channels))
                .map(|c| format!("{:.0}", c.fill.as_ms_f32()))
                .collect();
            println!(
                "t={} ms valves={} fills=[{}] latched={:?}",
                s.now_ms,
                paul_emulator::bench::modes_text(&s.outputs),
                fills.join(","),
                s.state.latched
            );
        }
    }
    bench.stop();
    Ok(())
}
