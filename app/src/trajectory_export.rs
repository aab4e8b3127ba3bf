//! Exports a planned trajectory as JSON, CSV and a ROS `trajectory_msgs/JointTrajectory`-shaped
//! JSON (the formats live in `lilac_core::hsr::export`), and writes them to files.

use lilac_core::hsr::export;
use lilac_core::pipeline::TrajectoryOutput;

/// The trajectory as pretty JSON (`lilac_core::hsr::export::trajectory_json`).
pub fn to_json(episode_id: &str, traj: &TrajectoryOutput) -> String {
    export::trajectory_json_string(episode_id, traj)
}

/// One row per step (`lilac_core::hsr::export::trajectory_csv`).
pub fn to_csv(traj: &TrajectoryOutput) -> String {
    export::trajectory_csv(traj)
}

/// The executed plan as a `trajectory_msgs/JointTrajectory`-shaped JSON, 20 Hz plus every waypoint.
pub fn to_joint_trajectory_json(traj: &TrajectoryOutput) -> String {
    export::ros_joint_trajectory_json(traj, export::DEFAULT_SAMPLE_PERIOD_S)
}

/// Writes `json` and `csv` as `{dir}/{episode_id}-trajectory.json` and `.csv`, creating `dir`;
/// returns the common path without extension.
#[cfg(not(target_arch = "wasm32"))]
pub fn write_files(
    dir: &std::path::Path,
    episode_id: &str,
    json: &str,
    csv: &str,
) -> std::io::Result<std::path::PathBuf> {
    let base = dir.join(format!("{episode_id}-trajectory"));
    std::fs::create_dir_all(dir)?;
    std::fs::write(base.with_extension("json"), json)?;
    std::fs::write(base.with_extension("csv"), csv)?;
    Ok(base)
}

/// Writes the JointTrajectory JSON as `{dir}/{episode_id}-joint_trajectory.json`, creating `dir`;
/// returns its path.
#[cfg(not(target_arch = "wasm32"))]
pub fn write_joint_trajectory(
    dir: &std::path::Path,
    episode_id: &str,
    json: &str,
) -> std::io::Result<std::path::PathBuf> {
    let path = dir.join(format!("{episode_id}-joint_trajectory.json"));
    std::fs::create_dir_all(dir)?;
    std::fs::write(&path, json)?;
    Ok(path)
}

#[cfg(all(test, not(target_arch = "wasm32")))]
mod tests {
    #[test]
    fn write_files_writes_json_and_csv_beside_each_other() {
        let dir = std::env::temp_dir().join(format!("lilac-export-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let base = super::write_files(&dir, "ep-1", "{}", "step\n").expect("writes");
        assert_eq!(base, dir.join("ep-1-trajectory"));
        assert_eq!(
            std::fs::read_to_string(dir.join("ep-1-trajectory.json")).unwrap(),
            "{}"
        );
        assert_eq!(
            std::fs::read_to_string(dir.join("ep-1-trajectory.csv")).unwrap(),
            "step\n"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
