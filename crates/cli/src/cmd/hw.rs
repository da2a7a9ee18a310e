//! `pinch hw emulate|scan|gripper`: the Dynamixel bus of the real gripper, and its emulator.

use anyhow::{Context, ensure};
use pinch_core::GRIPPER_JOINT_COUNT;
use pinch_hw::DxlBus;
use pinch_hw::control_table::{MODEL_2XL430_W250, MODEL_XL430_W250};
use pinch_hw::emulator::{Emulator, EmulatorConfig, RandomFaults};
use pinch_hw::gripper::{GripperConfig, HwGripper, JOINT_NAMES};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: HwCommand,
}

#[derive(clap::Subcommand)]
enum HwCommand {
    /// Emulate XL430 motors on a pseudo-terminal; prints the port to connect to, then serves it.
    Emulate(EmulateArgs),
    /// List the motors that answer a broadcast ping, with model and firmware.
    Scan {
        /// Serial port of the U2D2 (or the emulator's port).
        #[arg(long)]
        port: PathBuf,
        #[arg(long, default_value_t = 57_600)]
        baud: u32,
        /// Wait for answers this long beyond their transfer time, milliseconds.
        #[arg(long, default_value_t = 50)]
        timeout_ms: u64,
        #[arg(long)]
        json: bool,
    },
    /// Drive the gripper described by a config file (see assets/gripper_hw.toml).
    Gripper(GripperArgs),
}

#[derive(clap::Args)]
struct EmulateArgs {
    /// Motor IDs, e.g. `1-8` or `1,2,5-7`.
    #[arg(long, default_value = "1-8")]
    ids: String,
    /// Also make a symlink at PATH to the pty (replacing an older symlink, never a file).
    #[arg(long, value_name = "PATH")]
    pty_link: Option<PathBuf>,
    /// Stop after this many seconds (default: run until killed).
    #[arg(long)]
    duration_s: Option<f64>,
    /// Fault injection: probability that a status packet is dropped.
    #[arg(long, default_value_t = 0.0)]
    drop_prob: f64,
    /// Fault injection: probability that a status packet has one bit flipped.
    #[arg(long, default_value_t = 0.0)]
    corrupt_prob: f64,
    /// Fault injection: extra delay before every status packet, milliseconds.
    #[arg(long, default_value_t = 0.0)]
    delay_ms: f64,
    /// Seed of the random faults.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

#[derive(clap::Args)]
struct GripperArgs {
    /// Serial port of the gripper's bus.
    #[arg(long)]
    port: PathBuf,
    /// Gripper hardware config (TOML), e.g. assets/gripper_hw.toml.
    #[arg(long)]
    config: PathBuf,
    /// Override the config's baud rate.
    #[arg(long)]
    baud: Option<u32>,
    #[arg(long, global = true)]
    json: bool,
    #[command(subcommand)]
    action: GripperAction,
}

#[derive(clap::Subcommand)]
enum GripperAction {
    /// Positions, velocities, load, voltage, temperature, torque and hardware errors per joint.
    Status,
    /// Enable torque and move to the config's home posture (torque stays on).
    Home {
        #[arg(long, default_value_t = 5.0)]
        wait_s: f64,
        #[arg(long, default_value_t = 0.01)]
        tolerance_rad: f64,
    },
    /// Enable torque and move to eight joint angles, radians (right 1–4, left 1–4).
    Move {
        #[arg(value_delimiter = ',', allow_negative_numbers = true, required = true)]
        q: Vec<f64>,
        #[arg(long, default_value_t = 5.0)]
        wait_s: f64,
        #[arg(long, default_value_t = 0.01)]
        tolerance_rad: f64,
    },
    /// Turn torque off on every motor.
    Off,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        HwCommand::Emulate(args) => emulate(args),
        HwCommand::Scan { port, baud, timeout_ms, json } => scan(&port, baud, timeout_ms, json),
        HwCommand::Gripper(args) => gripper(args),
    }
}

/// Parse `1-8`, `3`, `1,2,5-7` into motor IDs.
fn parse_ids(text: &str) -> anyhow::Result<Vec<u8>> {
    let mut ids = Vec::new();
    for part in text.split(',').map(str::trim) {
        let id = |s: &str| s.trim().parse::<u8>().with_context(|| format!("--ids: {s:?} is not a motor ID (0..=252)"));
        match part.split_once('-') {
            Some((first, last)) => {
                let (first, last) = (id(first)?, id(last)?);
                ensure!(first <= last, "--ids: range {part} runs backwards");
                ids.extend(first..=last);
            }
            None => ids.push(id(part)?),
        }
    }
    Ok(ids)
}

fn emulate(args: EmulateArgs) -> anyhow::Result<()> {
    let ids = parse_ids(&args.ids)?;
    for (name, p) in [("--drop-prob", args.drop_prob), ("--corrupt-prob", args.corrupt_prob)] {
        ensure!((0.0..=1.0).contains(&p), "{name} {p} is not a probability in [0, 1]");
    }
    ensure!(args.delay_ms.is_finite() && args.delay_ms >= 0.0, "--delay-ms {} must be ≥ 0", args.delay_ms);
    let mut config = EmulatorConfig::new(&ids);
    config.seed = args.seed;
    let emulator = Emulator::with_config(config).context("--ids")?;
    let faults = emulator.faults();
    if args.drop_prob > 0.0 || args.corrupt_prob > 0.0 {
        faults.random(Some(RandomFaults { drop_probability: args.drop_prob, corrupt_probability: args.corrupt_prob }));
    }
    let delay = Duration::try_from_secs_f64(args.delay_ms / 1000.0)
        .map_err(|_| anyhow::anyhow!("--delay-ms {:e} is too long to wait", args.delay_ms))?;
    let limit = serve_limit(args.duration_s)?;
    faults.delay_replies(delay);
    let port = match &args.pty_link {
        Some(link) => {
            make_link(emulator.device_path(), link)?;
            link.clone()
        }
        None => emulator.device_path().to_owned(),
    };
    println!("{}", port.display());
    eprintln!(
        "emulating {} 2XL430-W250 motor(s) (IDs {}) on {}; connect to {} (any baud rate)",
        ids.len(),
        args.ids,
        emulator.device_path().display(),
        port.display()
    );
    let result = serve(&emulator, limit);
    if let Some(link) = &args.pty_link {
        let _ = std::fs::remove_file(link);
    }
    result
}

/// How long `--duration-s` lets the emulator serve; `None` is until killed.
fn serve_limit(duration_s: Option<f64>) -> anyhow::Result<Option<Duration>> {
    duration_s.map(|s| wait_duration("--duration-s", s)).transpose()
}

/// `seconds` given to `flag` as a Duration: positive, finite and not too long to wait.
fn wait_duration(flag: &str, seconds: f64) -> anyhow::Result<Duration> {
    ensure!(seconds.is_finite() && seconds > 0.0, "{flag} {seconds} must be a positive number of seconds");
    Duration::try_from_secs_f64(seconds).map_err(|_| anyhow::anyhow!("{flag} {seconds:e} is too long to wait"))
}

fn serve(emulator: &Emulator, limit: Option<Duration>) -> anyhow::Result<()> {
    let start = Instant::now();
    while limit.is_none_or(|limit| start.elapsed() < limit) {
        ensure!(emulator.is_running(), "the emulator thread stopped");
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(())
}

/// Point `link` at `target` atomically: a symlink under a temporary name, renamed over `link`.
fn make_link(target: &Path, link: &Path) -> anyhow::Result<()> {
    if let Ok(meta) = std::fs::symlink_metadata(link) {
        ensure!(
            meta.file_type().is_symlink(),
            "--pty-link {}: exists and is not a symlink; refusing to replace it",
            link.display()
        );
    }
    let name = link.file_name().with_context(|| format!("--pty-link {}: not a file path", link.display()))?;
    let temporary = link.with_file_name(format!(".{}.tmp{}", name.to_string_lossy(), std::process::id()));
    let _ = std::fs::remove_file(&temporary);
    std::os::unix::fs::symlink(target, &temporary).with_context(|| format!("--pty-link {}", link.display()))?;
    std::fs::rename(&temporary, link).with_context(|| format!("--pty-link {}", link.display()))?;
    Ok(())
}

fn model_name(model: u16) -> &'static str {
    match model {
        MODEL_2XL430_W250 => "2XL430-W250",
        MODEL_XL430_W250 => "XL430-W250",
        _ => "unknown model",
    }
}

fn scan(port: &Path, baud: u32, timeout_ms: u64, json: bool) -> anyhow::Result<()> {
    // A scan waits this long for each of 253 IDs.
    ensure!((1..=10_000).contains(&timeout_ms), "--timeout-ms {timeout_ms}: expected 1..=10000 ms per ID");
    let mut bus = DxlBus::open(port, baud, Duration::from_millis(timeout_ms))
        .with_context(|| format!("--port {}", port.display()))?;
    let found = bus.scan()?;
    if json {
        let motors: Vec<_> = found
            .iter()
            .map(|m| serde_json::json!({"id": m.id, "model": m.model, "model_name": model_name(m.model), "firmware": m.firmware, "alert": m.alert}))
            .collect();
        println!("{}", serde_json::json!({ "port": port, "baud": baud, "motors": motors }));
    } else {
        println!("{:>3}  {:>5}  {:<13}  {:>8}  alert", "id", "model", "name", "firmware");
        for m in &found {
            println!(
                "{:>3}  {:>5}  {:<13}  {:>8}  {}",
                m.id,
                m.model,
                model_name(m.model),
                m.firmware,
                if m.alert { "yes" } else { "no" }
            );
        }
    }
    ensure!(
        !found.is_empty(),
        "no motor answered on {} at {baud} baud (check power, wiring and --baud)",
        port.display()
    );
    Ok(())
}

fn gripper(args: GripperArgs) -> anyhow::Result<()> {
    let mut config = GripperConfig::load(&args.config)?;
    if let Some(baud) = args.baud {
        config.baud = baud;
    }
    let targets = match &args.action {
        GripperAction::Move { q, .. } => Some(parse_targets(q)?),
        _ => None,
    };
    let mut gripper =
        HwGripper::open(&args.port, config).with_context(|| format!("gripper on {}", args.port.display()))?;
    match args.action {
        GripperAction::Status => print_status(&mut gripper, args.json),
        GripperAction::Home { wait_s, tolerance_rad } => {
            let home = gripper.home_targets();
            move_and_report(&mut gripper, &home, wait_s, tolerance_rad, args.json)
        }
        GripperAction::Move { wait_s, tolerance_rad, .. } => {
            let targets = targets.expect("parsed above");
            move_and_report(&mut gripper, &targets, wait_s, tolerance_rad, args.json)
        }
        GripperAction::Off => {
            gripper.disable_torque()?;
            println!("torque off on all {GRIPPER_JOINT_COUNT} motors");
            Ok(())
        }
    }
}

fn parse_targets(q: &[f64]) -> anyhow::Result<[f64; GRIPPER_JOINT_COUNT]> {
    q.try_into().map_err(|_| {
        anyhow::anyhow!(
            "move takes {GRIPPER_JOINT_COUNT} joint angles (right finger 1–4, left finger 1–4), got {}",
            q.len()
        )
    })
}

fn move_and_report(
    gripper: &mut HwGripper,
    targets: &[f64; GRIPPER_JOINT_COUNT],
    wait_s: f64,
    tolerance_rad: f64,
    json: bool,
) -> anyhow::Result<()> {
    let wait = wait_duration("--wait-s", wait_s)?;
    ensure!(tolerance_rad.is_finite() && tolerance_rad > 0.0, "--tolerance-rad {tolerance_rad} must be positive");
    // Refuse an out-of-limits target before torque is touched.
    gripper.check_targets(targets)?;
    gripper.enable_torque()?;
    let state = gripper.move_to(targets, tolerance_rad, wait)?;
    if json {
        println!("{}", serde_json::json!({ "joints": JOINT_NAMES, "positions_rad": state.positions_rad }));
    } else {
        for (name, q) in JOINT_NAMES.iter().zip(&state.positions_rad) {
            println!("{name:<13} {q:>8.4} rad");
        }
    }
    Ok(())
}

fn print_status(gripper: &mut HwGripper, json: bool) -> anyhow::Result<()> {
    let statuses = gripper.status()?;
    if json {
        let rows: Vec<_> = statuses
            .iter()
            .map(|s| {
                serde_json::json!({
                    "joint": s.joint, "id": s.id, "position_rad": s.position_rad, "velocity_rad_s": s.velocity_rad_s,
                    "load_fraction": s.load_fraction, "voltage_v": s.voltage_v, "temperature_c": s.temperature_c,
                    "torque_enabled": s.torque_enabled, "moving": s.moving, "hardware_error": s.hardware_error.0,
                })
            })
            .collect();
        println!("{}", serde_json::json!({ "motors": rows }));
        return Ok(());
    }
    println!(
        "{:<13} {:>3} {:>9} {:>9} {:>7} {:>6} {:>5} {:>6}  hardware error",
        "joint", "id", "q rad", "q̇ rad/s", "load %", "volt", "°C", "torque"
    );
    for s in &statuses {
        println!(
            "{:<13} {:>3} {:>9.4} {:>9.4} {:>7.1} {:>6.1} {:>5.0} {:>6}  {}",
            s.joint,
            s.id,
            s.position_rad,
            s.velocity_rad_s,
            s.load_fraction * 100.0,
            s.voltage_v,
            s.temperature_c,
            if s.torque_enabled { "on" } else { "off" },
            if s.hardware_error.is_empty() { "-".to_string() } else { s.hardware_error.to_string() }
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn id_lists_and_ranges_parse() {
        assert_eq!(parse_ids("1-8").unwrap(), vec![1, 2, 3, 4, 5, 6, 7, 8]);
        assert_eq!(parse_ids("1,3, 5-6").unwrap(), vec![1, 3, 5, 6]);
        assert!(parse_ids("8-1").is_err());
        assert!(parse_ids("1-300").unwrap_err().to_string().contains("300"));
    }
}
