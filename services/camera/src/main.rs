//! `paul-camera --camera <name>`: one camera of the rig (see the library,
//! `paul_camera`): config and wiring only.

use std::process::ExitCode;

use clap::Parser;
use paul_common::runner::{load_config, run_service, usage_error, ServiceArgs};

/// Camera capture: grabs frames (v4l2, file or simulated), detects the
/// beacon's LED spheres and publishes `<ns>/camera/<cam>/blobs` and
/// throttled images. One process per `[[cameras]]` entry.
#[derive(Parser)]
#[command(name = "paul-camera", version)]
struct Args {
    #[command(flatten)]
    service: ServiceArgs,
    /// The camera to run, by its `[[cameras]] name` in the rig file.
    #[arg(long, value_name = "NAME")]
    camera: String,
}

fn main() -> ExitCode {
    let mut args = Args::parse();
    // Several camera processes run at once: each has its own instance name
    // and its own listen endpoint (see `paul_camera::rig::listen_endpoint`).
    if let Ok(cfg) = load_config(&args.service.config) {
        if let Err(e) = paul_camera::rig::camera_section(&cfg, &args.camera) {
            return usage_error("camera", e);
        }
        if args.service.zenoh.listen.is_empty() {
            if let Some(ep) = paul_camera::rig::listen_endpoint(&cfg, &args.camera) {
                args.service.zenoh.listen = vec![ep];
            }
        }
    }
    if args.service.instance.is_none() {
        args.service.instance = Some(args.camera.clone());
    }
    let cam = args.camera;
    run_service(
        "camera",
        args.service,
        paul_camera::summary,
        move |ctx| async move {
            let shutdown = ctx.shutdown.clone().wait();
            paul_camera::run(ctx.config, ctx.session, cam, shutdown).await
        },
    )
}
