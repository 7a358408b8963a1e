//! `paulctl calibrate`: camera calibration the way a lab does it, from the
//! cameras' own images (`<ns>/camera/<cam>/image`) only. `intrinsics`
//! collects views of the checkerboard (11 × 8 squares of 20 mm) held at many
//! places and angles in front of one camera and runs OpenCV's calibration;
//! `extrinsics` takes one still view of the board on the rig's calibration
//! mark and gives each calibrated camera its pose in the rig frame. Both
//! write the rig's calibration file (`[calibration] file`, OpenCV YAML).
//! The images are read and the estimates made by the triangulator
//! (`<ns>/triangulator/{board,intrinsics,extrinsics}`), which links OpenCV,
//! so `paulctl` does not.
//!
//! On the simulated rig the command also places the board, through
//! `<ns>/sim/control` (the renderer draws it); on a real rig a person moves
//! the board while the command collects views.

use std::path::Path;
use std::time::Duration;

use anyhow::Context as _;
use paul_common::calibration::{Calibration, CameraCalibration, Extrinsics, MIN_VIEWS};
use paul_common::msg::{
    BoardPlacement, BoardTruth, BoardView, BoardViewRequest, ExtrinsicsRequest, IntrinsicsRequest,
    SimControl, SimFaults,
};
use paul_common::query::query;
use paul_common::runner::ServiceArgs;
use paul_common::session::Participant;
use paul_common::{Keys, LoadedConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use paul_common::alive::{require_alive, AliveWatch};

/// `paulctl calibrate`.
#[derive(Debug, Clone, clap::Args)]
pub struct CalibrateArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    #[command(subcommand)]
    pub cmd: CalibrateCmd,
}

/// What to calibrate.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum CalibrateCmd {
    /// One camera's lens (focal lengths, centre, distortion) from views of the
    /// board at many places and angles; refused when the RMS reprojection
    /// error is over 1 px.
    Intrinsics {
        /// The camera (a `[[cameras]]` name).
        #[arg(long)]
        camera: String,
        /// Views with the whole board found to collect.
        #[arg(long, default_value_t = 20)]
        views: usize,
        /// Seed of the board placements (simulated rig).
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Every calibrated camera's pose in the rig frame, from the board on the
    /// calibration mark. On a real rig, give the mark's pose (board → rig).
    Extrinsics {
        /// The board's origin (first inner corner) on the mark, rig frame, mm.
        #[arg(
            long,
            num_args = 3,
            allow_negative_numbers = true,
            requires = "board_quaternion"
        )]
        board_at_mm: Option<Vec<f64>>,
        /// The board's orientation on the mark, quaternion w x y z.
        #[arg(
            long,
            num_args = 4,
            allow_negative_numbers = true,
            requires = "board_at_mm"
        )]
        board_quaternion: Option<Vec<f64>>,
    },
}

/// Longest wait for the triangulator to find the board in one image (it
/// waits up to 10 s for the image itself).
const BOARD_TIMEOUT: Duration = Duration::from_secs(20);
/// Longest wait for an estimate (OpenCV's fit over every view).
const ESTIMATE_TIMEOUT: Duration = Duration::from_secs(120);
/// Still views of the board on the mark averaged per camera.
const MARK_VIEWS: usize = 5;

/// Runs `paulctl calibrate`.
pub async fn run(a: CalibrateArgs, cfg: &LoadedConfig) -> anyhow::Result<()> {
    let file = cfg
        .rig
        .calibration
        .file
        .as_ref()
        .map(|f| cfg.resolve(f))
        .context("the rig file names no calibration file: set `[calibration] file`")?;
    let session = paul_common::session::open(cfg, Participant::Tool, &a.service.zenoh)
        .await
        .context("joining the rig's zenoh network")?;
    let keys = Keys::new(cfg.rig.rig.namespace.clone());
    require_alive(&session, &keys, "camera").await?;
    require_alive(&session, &keys, "triangulator").await?;
    let sim = is_alive(&session, &keys, "sim").await;
    let result = match a.cmd {
        CalibrateCmd::Intrinsics {
            camera,
            views,
            seed,
        } => intrinsics(&session, &keys, cfg, &file, &camera, views, seed, sim).await,
        CalibrateCmd::Extrinsics {
            board_at_mm,
            board_quaternion,
        } => {
            let given = board_at_mm.zip(board_quaternion).map(|(t, q)| BoardTruth {
                quaternion_wxyz: [q[0], q[1], q[2], q[3]],
                translation_mm: [t[0], t[1], t[2]],
            });
            extrinsics(&session, &keys, cfg, &file, given, sim).await
        }
    };
    if sim {
        let _ = place(&session, &keys, SimControl::HideBoard).await;
    }
    let _ = session.close().await;
    result
}

async fn is_alive(session: &zenoh::Session, keys: &Keys, service: &str) -> bool {
    match AliveWatch::new(session, keys).await {
        Ok(mut w) => w
            .until_all(&[service.to_string()], Duration::from_secs(2))
            .await
            .is_ok(),
        Err(_) => false,
    }
}

/// Sends a board request to the simulated rig.
async fn place(
    session: &zenoh::Session,
    keys: &Keys,
    req: SimControl,
) -> anyhow::Result<SimFaults> {
    Ok(query(session, &keys.sim_control(), &req, Duration::from_secs(5)).await?)
}

/// The board as the triangulator finds it in the first image of `cam`
/// captured from now on.
async fn board_now(session: &zenoh::Session, keys: &Keys, cam: &str) -> anyhow::Result<BoardView> {
    let req = BoardViewRequest {
        camera: cam.to_string(),
        after_ns: paul_common::now_ns(),
    };
    Ok(query(session, &keys.triangulator_board(), &req, BOARD_TIMEOUT).await?)
}

#[allow(clippy::too_many_arguments)]
async fn intrinsics(
    session: &zenoh::Session,
    keys: &Keys,
    cfg: &LoadedConfig,
    file: &Path,
    cam: &str,
    views: usize,
    seed: u64,
    sim: bool,
) -> anyhow::Result<()> {
    anyhow::ensure!(
        cfg.rig.cameras.iter().any(|c| c.name == cam),
        "--camera {cam}: the rig file has no such camera ({})",
        cfg.rig
            .cameras
            .iter()
            .map(|c| c.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    anyhow::ensure!(
        views >= MIN_VIEWS,
        "--views {views}: at least {MIN_VIEWS} are needed"
    );
    if !sim {
        eprintln!(
            "paulctl: hold the board in front of {cam} and move it: {views} views to collect"
        );
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut found, mut size) = (Vec::new(), (0, 0));
    let mut tries = 0;
    while found.len() < views {
        tries += 1;
        anyhow::ensure!(
            tries <= views * 4,
            "only {} of {views} views found the whole board in {} images",
            found.len(),
            tries - 1
        );
        if sim {
            let d = rng.gen_range(450.0..800.0);
            let at = BoardPlacement::Camera {
                camera: cam.to_string(),
                distance_mm: d,
                offset_mm: [
                    rng.gen_range(-0.28..0.28) * d,
                    rng.gen_range(-0.15..0.15) * d,
                ],
                tilt_deg: [rng.gen_range(-35.0..35.0), rng.gen_range(-35.0..35.0)],
                spin_deg: rng.gen_range(-20.0..20.0),
            };
            place(session, keys, SimControl::ShowBoard { board: at }).await?;
        }
        let view = board_now(session, keys, cam).await?;
        if let Some(c) = view.corners_px {
            found.push(c);
            size = (view.image_width, view.image_height);
            eprintln!("paulctl: {cam}: view {}/{views}", found.len());
        }
    }
    let req = IntrinsicsRequest {
        camera: cam.to_string(),
        image_width: size.0,
        image_height: size.1,
        views: found,
    };
    let c: CameraCalibration = query(
        session,
        &keys.triangulator_intrinsics(),
        &req,
        ESTIMATE_TIMEOUT,
    )
    .await?;
    println!(
        "{cam}: RMS reprojection error {:.3} px over {} views; fx {:.1} fy {:.1} cx {:.1} cy {:.1} px",
        c.rms_px,
        c.views,
        c.camera_matrix[0][0],
        c.camera_matrix[1][1],
        c.camera_matrix[0][2],
        c.camera_matrix[1][2]
    );
    let mut cal = load_or_new(file, cfg)?;
    cal.upsert(c);
    cal.save(file)
        .with_context(|| format!("writing {}", file.display()))?;
    println!("wrote {}", file.display());
    Ok(())
}

async fn extrinsics(
    session: &zenoh::Session,
    keys: &Keys,
    cfg: &LoadedConfig,
    file: &Path,
    given: Option<BoardTruth>,
    sim: bool,
) -> anyhow::Result<()> {
    let mut cal = Calibration::load(file).with_context(|| {
        format!(
            "reading {}: calibrate the lenses first (`paulctl calibrate intrinsics --camera <cam>`)",
            file.display()
        )
    })?;
    let mark = match (given, sim) {
        (Some(b), _) => b,
        (None, true) => place(session, keys, SimControl::ShowBoard { board: BoardPlacement::Mark })
            .await?
            .board
            .context("the simulated rig did not say where the board is")?,
        (None, false) => anyhow::bail!(
            "put the board on the rig's calibration mark and give its pose: --board-at-mm X Y Z --board-quaternion W X Y Z"
        ),
    };
    let mut done = 0;
    for section in &cfg.rig.cameras {
        let Some(mut c) = cal.camera(&section.name).cloned() else {
            eprintln!(
                "paulctl: {} has no intrinsics in {}: skipped",
                section.name,
                file.display()
            );
            continue;
        };
        let mut shots = Vec::new();
        for _ in 0..MARK_VIEWS * 2 {
            if shots.len() == MARK_VIEWS {
                break;
            }
            if let Some(corners) = board_now(session, keys, &section.name).await?.corners_px {
                shots.push(corners);
            }
        }
        anyhow::ensure!(
            !shots.is_empty(),
            "the board was not found in the images of {}: it must be whole in view",
            section.name
        );
        let n = shots.len();
        let req = ExtrinsicsRequest {
            camera: c.clone(),
            views: shots,
            board: mark,
        };
        let e: Extrinsics = query(
            session,
            &keys.triangulator_extrinsics(),
            &req,
            ESTIMATE_TIMEOUT,
        )
        .await?;
        let p = e.position_mm();
        println!(
            "{}: at {:.1} {:.1} {:.1} mm in the rig frame, RMS {:.3} px over {} views",
            section.name, p[0], p[1], p[2], e.rms_px, n
        );
        c.extrinsics = Some(e);
        cal.upsert(c);
        done += 1;
    }
    anyhow::ensure!(
        done > 0,
        "no camera of the rig file has intrinsics in {}",
        file.display()
    );
    cal.save(file)
        .with_context(|| format!("writing {}", file.display()))?;
    println!("wrote {}", file.display());
    Ok(())
}

fn load_or_new(file: &Path, cfg: &LoadedConfig) -> anyhow::Result<Calibration> {
    if file.exists() {
        Calibration::load(file).with_context(|| format!("reading {}", file.display()))
    } else {
        Ok(Calibration {
            rig: cfg.rig.rig.id.clone(),
            cameras: Vec::new(),
        })
    }
}
