//! A lab's own Rust program moving the PAUL arm: one move through the
//! motion service with [`paul_common::motion::Motion`], then each step's
//! error. It links no plotting, no OpenCV and no service crate: the rig is
//! reached over its public zenoh keys only, as `paulctl move` does.
//!
//! ```text
//! paulctl up --config deploy/sim.toml &
//! cargo run -p paul-common --example move_to -- --config deploy/sim.toml \
//!     --position 20,-30,-375 --closed-loop
//! ```

use clap::Parser;
use paul_common::motion::{Motion, SteerArgs};
use paul_common::msg::{MoveRequest, MoveTarget};
use paul_common::runner::ServiceArgs;

/// One move of the PAUL arm to a tip position.
#[derive(Debug, Parser)]
struct Args {
    #[command(flatten)]
    service: ServiceArgs,
    /// Target tip position x,y,z in the rig frame, mm.
    #[arg(long, value_delimiter = ',', num_args = 1, allow_hyphen_values = true)]
    position: Vec<f64>,
    #[command(flatten)]
    steer: SteerArgs,
}

#[tokio::main]
async fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a = Args::parse();
    let [x, y, z] = a.position[..] else {
        return Err(format!("--position: expected x,y,z, got {:?}", a.position).into());
    };
    let cfg = paul_common::RigConfig::load(&a.service.config)?;
    let mut motion = Motion::open(&a.service, &cfg, &a.steer).await?;
    let target = MoveTarget {
        position_mm: [x, y, z],
        euler_zyx_deg: None,
    };
    let report = motion
        .move_to(&MoveRequest::new(target, a.steer.steering()))
        .await?;
    for (i, step) in report.steps.iter().enumerate() {
        println!("step {i}: {:.2} mm from the target", step.error_mm);
    }
    println!("end: {:?}", report.end);
    Ok(())
}
