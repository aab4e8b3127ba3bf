//! Exports a planned trajectory as JSON or CSV: end-effector poses (camera and odom frames), the
//! timed HSR joint trajectory and per-waypoint reachability; and writes both to files.

use lilac_core::pipeline::TrajectoryOutput;

/// The trajectory as pretty JSON.
pub fn to_json(episode_id: &str, traj: &TrajectoryOutput) -> String {
    let value = serde_json::json!({
        "episode": episode_id,
        "grasp": traj.grasp,
        "ee_trajectory_camera": traj.ee_poses,
        "ee_trajectory_odom": traj.plan.odom_from_hand,
        "hsr_start": traj.start,
        "joint_trajectory": traj.plan.trajectory,
        "waypoints": traj.plan.waypoints,
    });
    serde_json::to_string_pretty(&value).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
}

/// One row per step: time, camera-frame pose, the eight whole-body joints, reachability.
pub fn to_csv(traj: &TrajectoryOutput) -> String {
    let mut out = String::from(
        "step,time_s,x_m,y_m,z_m,qx,qy,qz,qw,odom_x,odom_y,odom_t,arm_lift,arm_flex,arm_roll,wrist_flex,wrist_roll,reachable,limit_hits\n",
    );
    for (t, pose) in traj.ee_poses.iter().enumerate() {
        let wp = traj.plan.trajectory.points.get(t);
        let report = traj.plan.waypoints.get(t);
        let time = wp.map_or(f64::NAN, |w| w.time_s);
        let q = wp.map_or([f64::NAN; 8], |w| w.positions);
        let p = pose.position;
        let r = pose.rotation;
        let joints: Vec<String> = q.iter().map(|v| format!("{v:.6}")).collect();
        out.push_str(&format!(
            "{t},{time:.4},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{},{},{}\n",
            p[0],
            p[1],
            p[2],
            r[0],
            r[1],
            r[2],
            r[3],
            joints.join(","),
            report.is_some_and(|w| w.reachable),
            report.map_or(String::new(), |w| w.limit_hits.join(" ")),
        ));
    }
    out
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
