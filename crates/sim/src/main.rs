//! `mimikry-sim`: the virtual studio on the command line.

#![forbid(unsafe_code)]

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use mimikry_geometry::{PoseFile, Rig};
use mimikry_sim::occlusion::Body;
use mimikry_sim::rays::{RayOptions, rng_for, write_ray_recording};
use mimikry_sim::render::{
    Board, BoardOptions, FrameOptions, random_board_view, render_board, render_frame,
};
use mimikry_sim::{Motion, MotionOptions, Placement};

const MOTION_HELP: &str = "Motion: builtin:tpose, builtin:walk, builtin:wave, builtin:squat, builtin:turn, \
the hard ones builtin:kick, builtin:jump, builtin:spin, builtin:crouch, builtin:cross, builtin:behind, \
a BVH clip (FILE.bvh, with --marker-map), or a joints CSV (FILE.csv, millimetres)";

/// The Mimikry virtual studio: simulated cameras and actor, with ground truth.
#[derive(Debug, Parser)]
#[command(name = "mimikry-sim", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Write a ray recording (.mrec) as if every camera of the rig had
    /// detected the markers it sees, and the truth joints CSV.
    Rays(RaysArgs),
    /// Render 8-bit grey PGM frames as one camera sees the markers, with
    /// blobs.csv holding the true centre of every visible marker.
    Frames(FramesArgs),
    /// Render a chessboard as one camera sees it (the floor target, or random
    /// intrinsic-calibration views), with its true pose and corners beside it.
    Board(BoardArgs),
    /// Write a wand calibration's ray recording: the L-frame on the floor
    /// (markers at 0,0 / 1000,0 / 0,500 mm), a pause, then the wand
    /// (markers 0, 150 and 500 mm along it) waved through the volume; with
    /// --intrinsics, each camera's camera_info YAML beside it.
    Wand(WandArgs),
    /// Write a rig file in which every camera has its own lens, spread
    /// about the rig's as units of one camera model spread (focal length,
    /// principal point, distortion; poses unchanged).
    Lenses(LensesArgs),
}

#[derive(Debug, Args)]
struct LensesArgs {
    /// Rig: builtin:ring6 or another built-in, or a rig TOML file.
    #[arg(long)]
    rig: String,
    /// The spread: pi-noir-v2 (focal 1 %, principal point 10 px, k1 0.02,
    /// k2 0.05, tangential 0.0005; one standard deviation) or none.
    #[arg(long, default_value = "pi-noir-v2")]
    spread: String,
    /// Focal length's spread instead of the preset's, percent.
    #[arg(long)]
    focal_pct: Option<f64>,
    /// Principal point's spread instead of the preset's, pixels.
    #[arg(long)]
    principal_px: Option<f64>,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The rig TOML file to write.
    #[arg(long)]
    out: PathBuf,
}

/// How the virtual cameras are timed.
#[derive(Debug, Args)]
struct TimingArgs {
    /// Camera timing: triggered (every camera sees the trigger's instant,
    /// the ideal), pi-v2 (free-running, 23.3 ms rolling-shutter readout,
    /// 1 ms exposure) or global-shutter (free-running, 1 ms exposure).
    #[arg(long, default_value = "triggered", value_parser = mimikry_sim::timing::PRESETS)]
    timing: String,
    /// Free-running cameras' frame rate (default: --fps; the Pi v2 reads
    /// 1640x1232 at most 41 times a second).
    #[arg(long)]
    camera_fps: Option<f64>,
    /// Free-running spotters' clocks are off by up to this much either way,
    /// milliseconds (random per camera, from --seed).
    #[arg(long, default_value_t = 20.0)]
    clock_offset_ms: f64,
    /// Free-running spotters' clocks drift by up to this much either way,
    /// parts per million.
    #[arg(long, default_value_t = 0.0)]
    drift_ppm: f64,
}

impl TimingArgs {
    /// Each camera's timing for a rig of `cameras` at `fps`, or `None` for
    /// triggered cameras.
    fn timings(
        &self,
        cameras: usize,
        fps: f64,
        seed: u64,
    ) -> Result<Option<Vec<mimikry_sim::timing::CameraTiming>>> {
        if self.timing == "triggered" {
            return Ok(None);
        }
        Ok(Some(mimikry_sim::timing::free_running(
            &self.timing,
            cameras,
            self.camera_fps.unwrap_or(fps),
            self.clock_offset_ms * 1e-3,
            self.drift_ppm,
            seed,
        )?))
    }
}

#[derive(Debug, Args)]
struct WandArgs {
    /// Rig: builtin:ring6 or another built-in, or a rig TOML file.
    #[arg(long)]
    rig: String,
    /// How long the wand is waved, seconds.
    #[arg(long, default_value_t = 60.0)]
    seconds: f64,
    /// How long the L-frame is seen first, seconds.
    #[arg(long, default_value_t = 2.0)]
    l_frame_s: f64,
    /// The L-frame's marker centres above the floor, millimetres (a real
    /// frame's: a marker's radius plus the frame's thickness; 0: their
    /// centres on the floor's plane).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    l_frame_height_mm: f64,
    /// Frames per second.
    #[arg(long, default_value_t = 60.0)]
    fps: f64,
    /// Gaussian pixel noise per axis, pixels.
    #[arg(long, default_value_t = 0.2)]
    noise_px: f64,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The ray recording to write.
    #[arg(long)]
    out: PathBuf,
    /// A directory to write each camera's intrinsics to, as NAME.yaml.
    #[arg(long)]
    intrinsics: Option<PathBuf>,
    /// The wand's markers along it, millimetres from the first (`0`: a
    /// single waved marker).
    #[arg(long, default_value = "0,150,500")]
    wand_mm: String,
    #[command(flatten)]
    timing: TimingArgs,
}

/// The wand's marker offsets of `--wand-mm`, metres: the first at 0, each
/// further along than the one before.
fn wand_offsets_m(text: &str) -> Result<Vec<f64>> {
    let offsets = text
        .split(',')
        .map(|v| {
            v.trim()
                .parse::<f64>()
                .map(|mm| mm / 1000.0)
                .with_context(|| format!("--wand-mm: {v:?} in {text:?} is not millimetres"))
        })
        .collect::<Result<Vec<f64>>>()?;
    let increasing = offsets.windows(2).all(|w| w[1] > w[0]);
    if offsets.first() != Some(&0.0) || !increasing || offsets.iter().any(|v| !v.is_finite()) {
        bail!("--wand-mm must start at 0 and increase, got {text:?}");
    }
    Ok(offsets)
}

#[derive(Debug, Args)]
struct MotionArgs {
    /// Rig: builtin:ring4, builtin:ring6, builtin:ring8 or a rig TOML file.
    #[arg(long)]
    rig: String,
    #[arg(long, help = MOTION_HELP)]
    motion: String,
    /// Marker map for BVH clips: builtin:cmu, builtin:biovision or a TOML
    /// file (default: the built-in map whose joints the clip has).
    #[arg(long)]
    marker_map: Option<String>,
    /// Frames to write (default: the whole motion with its T-pose lead-in).
    #[arg(long)]
    frames: Option<u64>,
    /// Frame rate, frames per second.
    #[arg(long, default_value_t = 60.0)]
    fps: f64,
    /// Random seed (every output is deterministic for a seed).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Frames of T-pose before the motion (then a 1 s blend into it).
    #[arg(long, default_value_t = 60)]
    tpose_frames: u32,
    /// Where the actor starts: x,y in metres and facing in degrees from +X.
    #[arg(long, value_name = "X,Y,YAW_DEG", allow_hyphen_values = true)]
    place: Option<Placement>,
    /// Body size factor.
    #[arg(long, default_value_t = 1.0)]
    scale: f64,
    /// How far each marker sits off the studio body's place, at most,
    /// millimetres: this actor's own shift (half to all of it) in a
    /// direction fixed in its segment, from --seed. 0: none.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    marker_shift_mm: f64,
    /// Soft-tissue wobble of every marker, at most this much per axis,
    /// millimetres (smooth, 1 to 3 Hz). 0: none.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    wobble_mm: f64,
}

impl MotionArgs {
    fn load(&self) -> Result<(Rig, Motion)> {
        let rig = Rig::load(&self.rig)?;
        let options = MotionOptions {
            fps: self.fps,
            tpose_frames: self.tpose_frames,
            place: self.place.unwrap_or_default(),
            scale: self.scale,
            skin: mimikry_sim::skin::Skin {
                shift_m: self.marker_shift_mm / 1000.0,
                wobble_m: self.wobble_mm / 1000.0,
                seed: self.seed,
            },
        };
        let motion = Motion::load(&self.motion, self.marker_map.as_deref(), options)?;
        Ok((rig, motion))
    }
}

#[derive(Debug, Args)]
struct RaysArgs {
    #[command(flatten)]
    motion: MotionArgs,
    /// Gaussian pixel noise per axis, pixels.
    #[arg(long, default_value_t = 0.0)]
    noise_px: f64,
    /// Probability that a visible marker is missed.
    #[arg(long, default_value_t = 0.0)]
    dropout: f64,
    /// False detections per camera per frame.
    #[arg(long, default_value_t = 0)]
    ghosts: u32,
    /// The ray recording to write.
    #[arg(long)]
    out: PathBuf,
    /// The truth joints CSV to write (millimetres).
    #[arg(long)]
    truth: PathBuf,
    #[command(flatten)]
    timing: TimingArgs,
}

#[derive(Debug, Args)]
struct FramesArgs {
    #[command(flatten)]
    motion: MotionArgs,
    /// The camera of the rig.
    #[arg(long)]
    camera: String,
    /// Sensor noise, grey levels.
    #[arg(long, default_value_t = FrameOptions::default().sensor_noise)]
    sensor_noise: f64,
    /// Ambient light amplitude, grey levels (0 = a dark studio).
    #[arg(long, default_value_t = 0.0)]
    ambient: f64,
    /// Output directory (created).
    #[arg(long)]
    out: PathBuf,
}

#[derive(Debug, Args)]
struct BoardArgs {
    /// Rig: builtin:ring4, builtin:ring6, builtin:ring8 or a rig TOML file.
    #[arg(long)]
    rig: String,
    /// The camera of the rig.
    #[arg(long)]
    camera: String,
    /// Inner corners, COLSxROWS (the floor target is 11x8).
    #[arg(long, default_value = "11x8")]
    board: String,
    /// Square size, millimetres.
    #[arg(long, default_value_t = 121.0)]
    square_mm: f64,
    /// floor: the board lies on the floor at the world origin and the camera
    /// has its rig pose; random: random views for intrinsic calibration.
    #[arg(long, default_value = "floor", value_parser = ["floor", "random"])]
    pose: String,
    /// With --pose random: how many views (written into the --out directory).
    #[arg(long, default_value_t = 1)]
    views: u32,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Sensor noise, grey levels.
    #[arg(long, default_value_t = BoardOptions::default().sensor_noise)]
    sensor_noise: f64,
    /// Output: FILE.pgm for one image (FILE.pose.toml and FILE.corners.csv
    /// beside it), a directory for several views.
    #[arg(long)]
    out: PathBuf,
}

fn lenses(a: LensesArgs) -> Result<()> {
    let rig = Rig::load(&a.rig)?;
    let mut spread = mimikry_sim::lenses::LensSpread::preset(&a.spread)?;
    for (v, given, what) in [
        (
            &mut spread.focal,
            a.focal_pct.map(|p| p / 100.0),
            "--focal-pct",
        ),
        (&mut spread.principal_px, a.principal_px, "--principal-px"),
    ] {
        if let Some(g) = given {
            if !(g.is_finite() && g >= 0.0) {
                bail!("{what}: must be zero or positive, got {g}");
            }
            *v = g;
        }
    }
    let spread_rig = mimikry_sim::lenses::spread_lenses(&rig, &spread, a.seed)?;
    std::fs::write(&a.out, spread_rig.to_toml())
        .with_context(|| format!("writing {}", a.out.display()))?;
    for (truth, c) in rig.cameras().iter().zip(spread_rig.cameras()) {
        let diff = mimikry_sim::lenses::lens_difference(&truth.intrinsics, &c.intrinsics);
        println!("{}: {diff}", c.name);
    }
    Ok(())
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Rays(a) => rays(a),
        Command::Frames(a) => frames(a),
        Command::Board(a) => board(a),
        Command::Wand(a) => wand(a),
        Command::Lenses(a) => lenses(a),
    };
    if let Err(e) = result {
        eprintln!("mimikry-sim: {e:#}");
        std::process::exit(1);
    }
}

fn wand(a: WandArgs) -> Result<()> {
    let rig = Rig::load(&a.rig)?;
    for (name, v) in [
        ("--seconds", a.seconds),
        ("--l-frame-s", a.l_frame_s),
        ("--fps", a.fps),
    ] {
        if !(v.is_finite() && v > 0.0) {
            bail!("{name} must be positive, got {v}");
        }
    }
    if !(a.noise_px.is_finite() && a.noise_px >= 0.0) {
        bail!("--noise-px must be zero or positive, got {}", a.noise_px);
    }
    let h = a.l_frame_height_mm;
    if !(h.is_finite() && (0.0..=500.0).contains(&h)) {
        bail!("--l-frame-height-mm must be 0 to 500 (the marker centres above the floor), got {h}");
    }
    let recording = mimikry_sim::wand::WandRecording {
        wave: mimikry_sim::wand::WandWave {
            offsets_m: wand_offsets_m(&a.wand_mm)?,
            ..Default::default()
        },
        l_frame_s: a.l_frame_s,
        l_frame_height_m: h / 1000.0,
        wave_s: a.seconds,
        rate_hz: a.fps,
        noise_px: a.noise_px,
        seed: a.seed,
        timings: a.timing.timings(rig.cameras().len(), a.fps, a.seed)?,
        ..Default::default()
    };
    let frames = mimikry_sim::wand::write_wand_recording(&rig, &recording, &a.out)?;
    if let Some(dir) = &a.intrinsics {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        for c in rig.cameras() {
            mimikry_geometry::write_camera_info(
                &dir.join(format!("{}.yaml", c.name)),
                &c.name,
                &c.intrinsics,
            )?;
        }
    }
    println!("{frames} frames written to {}", a.out.display());
    Ok(())
}

fn rays(a: RaysArgs) -> Result<()> {
    let (rig, motion) = a.motion.load()?;
    if !(0.0..=1.0).contains(&a.dropout) {
        bail!("--dropout must be between 0 and 1, got {}", a.dropout);
    }
    if !(a.noise_px.is_finite() && a.noise_px >= 0.0) {
        bail!("--noise-px must be zero or positive, got {}", a.noise_px);
    }
    let options = RayOptions {
        noise_px: a.noise_px,
        dropout: a.dropout,
        ghosts: a.ghosts,
        seed: a.motion.seed,
    };
    let timings = a
        .timing
        .timings(rig.cameras().len(), a.motion.fps, a.motion.seed)?;
    let summary = if let Some(timings) = timings {
        mimikry_sim::rays::write_timed_ray_recording(
            &rig,
            &motion,
            a.motion.frames,
            &options,
            &timings,
            &a.out,
            &a.truth,
        )?
    } else {
        write_ray_recording(&rig, &motion, a.motion.frames, &options, &a.out, &a.truth)?
    };
    println!(
        "wrote {} frames, {} rays from {} cameras to {} (truth: {})",
        summary.frames,
        summary.rays,
        rig.cameras().len(),
        a.out.display(),
        a.truth.display()
    );
    Ok(())
}

fn frames(a: FramesArgs) -> Result<()> {
    let (rig, motion) = a.motion.load()?;
    let camera = rig.camera(&a.camera).with_context(|| {
        format!(
            "--camera: rig {} has no camera {:?}",
            rig.source_name, a.camera
        )
    })?;
    let index = rig
        .cameras()
        .iter()
        .position(|c| c.name == a.camera)
        .unwrap_or(0);
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let options = FrameOptions {
        sensor_noise: a.sensor_noise,
        ambient: a.ambient,
        ..FrameOptions::default()
    };
    let frames = a.motion.frames.unwrap_or_else(|| motion.natural_frames());
    let blobs_path = a.out.join("blobs.csv");
    let mut blobs = std::io::BufWriter::new(
        std::fs::File::create(&blobs_path)
            .with_context(|| format!("creating {}", blobs_path.display()))?,
    );
    writeln!(blobs, "file,x_px,y_px,area_px,mean_intensity")?;
    for k in 0..frames {
        let markers = motion.markers_at_frame(k);
        let body = Body::from_markers(&markers);
        let mut rng = rng_for(a.motion.seed, k + 1, index);
        let (image, truth) = render_frame(camera, &markers, &body, &options, &mut rng);
        let name = format!("frame_{:06}.pgm", k + 1);
        image.write_pgm(&a.out.join(&name))?;
        for b in truth {
            writeln!(
                blobs,
                "{name},{:.4},{:.4},{:.2},{:.1}",
                b.centre.x, b.centre.y, b.area_px, b.mean_intensity
            )?;
        }
    }
    blobs.flush()?;
    println!(
        "wrote {frames} frames of {} to {}",
        a.camera,
        a.out.display()
    );
    Ok(())
}

fn write_board_view(
    view: &mimikry_geometry::Camera,
    board: &Board,
    spec: &str,
    options: &BoardOptions,
    seed: u64,
    n: u64,
    out: &std::path::Path,
) -> Result<()> {
    let mut rng = rng_for(seed, n, 0);
    let image = render_board(view, board, options, &mut rng)?;
    image.write_pgm(out)?;
    let pose = PoseFile::new(view.world_from_camera(), 0.0, spec, board.square_m * 1000.0);
    pose.write(&out.with_extension("pose.toml"))?;
    let corners_path = out.with_extension("corners.csv");
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(&corners_path)
            .with_context(|| format!("creating {}", corners_path.display()))?,
    );
    writeln!(f, "i,j,x_mm,y_mm,x_px,y_px")?;
    for (i, j, p) in board.corners() {
        if let Some(px) = view.project_point(&p) {
            writeln!(
                f,
                "{i},{j},{:.1},{:.1},{:.6},{:.6}",
                p.x * 1000.0,
                p.y * 1000.0,
                px.x,
                px.y
            )?;
        }
    }
    f.flush()?;
    Ok(())
}

fn board(a: BoardArgs) -> Result<()> {
    let rig = Rig::load(&a.rig)?;
    let camera = rig.camera(&a.camera).with_context(|| {
        format!(
            "--camera: rig {} has no camera {:?}",
            rig.source_name, a.camera
        )
    })?;
    let board = Board::parse(&a.board, a.square_mm)?;
    let options = BoardOptions {
        sensor_noise: a.sensor_noise,
        ..BoardOptions::default()
    };
    if a.pose == "floor" {
        write_board_view(camera, &board, &a.board, &options, a.seed, 0, &a.out)?;
        println!(
            "wrote {} ({} as {} sees it)",
            a.out.display(),
            a.board,
            a.camera
        );
        return Ok(());
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    for v in 0..a.views {
        let mut rng = rng_for(a.seed, u64::from(v) + 1, 1);
        let view = random_board_view(camera, &board, &mut rng).with_context(|| {
            format!(
                "no view of a {} board fits the image of {}",
                a.board, a.camera
            )
        })?;
        let path = a.out.join(format!("view_{:03}.pgm", v + 1));
        write_board_view(
            &view,
            &board,
            &a.board,
            &options,
            a.seed,
            u64::from(v) + 1,
            &path,
        )?;
    }
    println!(
        "wrote {} views of a {} board to {}",
        a.views,
        a.board,
        a.out.display()
    );
    Ok(())
}
