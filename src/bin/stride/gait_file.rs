//! Gait files on the command line (`--from`, `--active-gait`): a gait of `stride gait
//! --json` or `stride optimize --json`, read with a size bound and checked against the robot
//! (its section state, and an active gait's input schedule), every error naming the flag and
//! the file.

use serde_json::Value;
use std::path::PathBuf;
use stride::active::optimize::Start;
use stride::catalog::RobotHandle;

/// The largest gait file read, bytes.
const MAX_GAIT_FILE: u64 = 4 << 20;

/// A gait file's `x` and, for an active gait, its `schedule`, checked against `robot`.
pub fn read_gait_file(
    file: &PathBuf,
    robot: &RobotHandle,
    flag: &str,
) -> Result<(Vec<f64>, Option<stride::active::schedule::Schedule>), String> {
    let name = file.display();
    let meta = std::fs::metadata(file).map_err(|e| format!("{flag} {name}: {e}"))?;
    if meta.len() > MAX_GAIT_FILE {
        return Err(format!(
            "{flag} {name}: {} bytes; a gait file has at most {MAX_GAIT_FILE}",
            meta.len()
        ));
    }
    let text = std::fs::read_to_string(file).map_err(|e| format!("{flag} {name}: {e}"))?;
    let v: Value =
        serde_json::from_str(&text).map_err(|e| format!("{flag} {name}: not JSON: {e}"))?;
    let gait = v.get("gait").unwrap_or(&v);
    // `x` (a list, as `stride optimize --json` writes it) or `fixed_point` (named, as
    // `stride gait --json` writes it)
    let named = |fp: &Value| -> Option<Vec<f64>> {
        robot
            .names()
            .iter()
            .map(|n| fp.get(n.as_str()).and_then(Value::as_f64))
            .collect()
    };
    let x: Vec<f64> = gait
        .get("x")
        .and_then(|x| serde_json::from_value(x.clone()).ok())
        .or_else(|| gait.get("fixed_point").and_then(named))
        .ok_or_else(|| {
            format!(
                "{flag} {name}: no section state `x` (a list of numbers) or `fixed_point` (named numbers)"
            )
        })?;
    if x.len() != robot.dim() || x.iter().any(|v| !v.is_finite()) {
        return Err(format!(
            "{flag} {name}: `x` must be {} finite numbers for {}",
            robot.dim(),
            robot.name()
        ));
    }
    match gait.get("schedule") {
        Some(s) => {
            let schedule: stride::active::schedule::Schedule = serde_json::from_value(s.clone())
                .map_err(|e| format!("{flag} {name}: a bad `schedule`: {e}"))?;
            let map = robot.active();
            let ok = schedule.nodes <= 64
                && schedule.fits(map.stance_inputs().len(), map.flight_inputs().len())
                && schedule.is_finite();
            if !ok {
                return Err(format!(
                    "{flag} {name}: its `schedule` is not one of {}",
                    robot.name()
                ));
            }
            Ok((x, Some(schedule)))
        }
        None => Ok((x, None)),
    }
}

/// The active gait in a gait file of `stride optimize --json` (its `x` and `schedule`, not
/// regridded), for the controller commands' `--active-gait`.
pub fn active_gait_file(file: &PathBuf, model: &str) -> Result<Start, String> {
    let robot = RobotHandle::load(model).map_err(|e| e.to_string())?;
    let (x, schedule) = read_gait_file(file, &robot, "--active-gait")?;
    let schedule = schedule.ok_or_else(|| {
        format!(
            "--active-gait {}: no `schedule` (not a gait of `stride optimize --json`)",
            file.display()
        )
    })?;
    Ok(Start { x, schedule })
}
