//! `gps-cli plot RUN` and the plots `train` writes at its end: the learning curves hold one
//! line per condition and quantity with one point per iteration, the correspondence figures
//! one heat-map cell per time step and demonstration and one line per demonstration.

mod common;

use common::*;
use std::path::Path;

const ITERATIONS: usize = 3;
const CONDITIONS: [&str; 3] = ["train_cw", "train_ccw", "train_elsewhere"];
const DEMOS: [&str; 3] = ["clockwise", "anticlockwise", "anticlockwise_elsewhere"];
/// The valve's horizon (time steps per episode).
const HORIZON: usize = 25;

/// The number of (x, y) points of every series line (the plots draw series 2 px wide; axes,
/// ticks and the legend frame are 1 px).
fn series_point_counts(svg: &str) -> Vec<usize> {
    svg.split("<polyline")
        .skip(1)
        .filter(|el| el.contains("stroke-width=\"2\""))
        .filter_map(|el| {
            let points = el.split("points=\"").nth(1)?.split('"').next()?;
            Some(points.split_whitespace().count())
        })
        .collect()
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn training_writes_learning_curves_and_correspondence_figures_with_every_iteration() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
    let out = dir.path().join("run");
    let iterations = ITERATIONS.to_string();
    train_valve(&out, &["--config", &config, "--iterations", &iterations]).expect_success("train");
    let curves = read(&out.join("plots/learning_curves.svg"));
    for title in [
        "mean LfD cost of the samples",
        "KL of the trajectory update",
        "dual variable η",
        "policy loss",
        "rotation_deg (solid: controller samples, dashed: policy)",
        "iteration",
        "KL (nats)",
        "rotation_deg (°)",
    ] {
        assert!(curves.contains(title), "learning curves lack `{title}`");
    }
    for c in CONDITIONS {
        assert!(
            curves.contains(&format!("{c} budget")),
            "no KL budget of {c}"
        );
        assert!(
            curves.contains(&format!("{c} policy")),
            "no policy measure of {c}"
        );
    }
    // Full lines over every iteration: cost, KL, η and the samples' measure per condition,
    // and the policy loss; the dashed lines (budgets, policy measures) are drawn in pieces.
    let full = series_point_counts(&curves)
        .into_iter()
        .filter(|&n| n == ITERATIONS)
        .count();
    assert_eq!(
        full,
        4 * CONDITIONS.len() + 1,
        "series with {ITERATIONS} points"
    );

    for c in CONDITIONS {
        let svg = read(&out.join(format!("plots/correspondence_{c}.svg")));
        assert!(svg.contains(&format!(
            "{c}: weights w(t, demo) at iteration {}",
            ITERATIONS - 1
        )));
        for d in DEMOS {
            assert!(
                svg.contains(d),
                "correspondence of {c} lacks demonstration {d}"
            );
        }
        let cells = svg.matches("<rect").count();
        assert!(cells > HORIZON * DEMOS.len(), "{cells} rectangles for {c}");
        let lines = series_point_counts(&svg);
        assert_eq!(
            lines.iter().filter(|&&n| n == ITERATIONS).count(),
            DEMOS.len(),
            "one mean-weight line per demonstration: {lines:?}"
        );
    }

    // `gps-cli plot` draws the same figures again from the run's log.
    let before = snapshot(&out.join("plots"));
    std::fs::remove_dir_all(out.join("plots")).unwrap();
    let printed = gps_cli(["plot", out.to_str().unwrap()]).expect_success("plot");
    assert_eq!(
        snapshot(&out.join("plots")),
        before,
        "plot equals train's plots"
    );
    assert_eq!(
        printed.stdout.lines().count(),
        1 + CONDITIONS.len(),
        "{}",
        printed.stdout
    );
}

#[test]
fn plot_of_a_folder_without_a_training_log_fails_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().display().to_string();
    gps_cli(["plot", folder.as_str()]).expect_error(
        "plot of an empty folder",
        &[&folder, "not a training run", "run.mcap"],
    );
    assert!(!dir.path().join("plots").exists(), "nothing written");
}
