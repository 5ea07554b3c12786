//! `eval --trace` writes a self-contained HTML page beside every JSON trace, and the page plays
//! in a real browser: headless Chromium opens it from the file, offline, finishes its first
//! frame without script or console errors, and draws a scene that is not one flat colour.
//!
//! Chromium comes from the Debian packages (`.ci/run` installs it). Without `chromium` on PATH
//! these tests fail, unless `SKIP_BROWSER_TESTS=1`, when they say so loudly and pass.

mod common;

use common::*;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The 3D view's background (`BACKGROUND` in the page), which locates the canvas in a
/// screenshot.
const VIEW_BACKGROUND: [u8; 3] = [0xee, 0xf2, 0xf7];

/// A valve hand-designed evaluation with traces (fast: no training): its `traces/` folder.
fn traces() -> &'static Path {
    static OUT: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &OUT.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("eval");
        let out_arg = out.display().to_string();
        gps_cli([
            "eval",
            "--task",
            "valve",
            "--method",
            "hand_designed",
            "--samples",
            "1",
            "--trace",
            "--out",
            &out_arg,
        ])
        .expect_success("eval --trace");
        (dir, out.join("traces"))
    })
    .1
}

/// `chromium` on PATH; None (after a loud message) only when `SKIP_BROWSER_TESTS=1`.
fn browser() -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    let found = std::env::split_paths(&path)
        .map(|d| d.join("chromium"))
        .find(|p| p.is_file());
    if found.is_none() && std::env::var("SKIP_BROWSER_TESTS").as_deref() == Ok("1") {
        eprintln!("\n!!!!! SKIP_BROWSER_TESTS=1: chromium is not on PATH, the HTML trace pages were NOT opened in a browser !!!!!\n");
        return None;
    }
    assert!(
        found.is_some(),
        "chromium is not on PATH: install it (`apt-get install chromium`, as .ci/run does) \
         or set SKIP_BROWSER_TESTS=1 to skip the browser tests"
    );
    found
}

/// Runs headless Chromium on `page` with `extra` arguments, console logging on stderr and a
/// fresh profile; returns (stdout, stderr), which go through files (a pipe would fill up and
/// stall the browser while this waits). Fails after a minute.
fn chromium(browser: &Path, page: &Path, extra: &[String]) -> (String, String) {
    let scratch = tempfile::tempdir().unwrap();
    let (out, err) = (scratch.path().join("stdout"), scratch.path().join("stderr"));
    let mut child = Command::new(browser)
        .args(["--headless=new", "--no-sandbox", "--disable-gpu"])
        .args([
            "--virtual-time-budget=3000",
            "--enable-logging=stderr",
            "--v=0",
        ])
        .arg(format!(
            "--user-data-dir={}",
            scratch.path().join("profile").display()
        ))
        .args(extra)
        .arg(format!("file://{}", page.canonicalize().unwrap().display()))
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out).unwrap())
        .stderr(std::fs::File::create(&err).unwrap())
        .spawn()
        .expect("start chromium");
    let deadline = Instant::now() + Duration::from_secs(60);
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            child.kill().ok();
            child.wait().ok();
            panic!(
                "chromium did not finish within a minute on {}",
                page.display()
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let text = |p: &Path| String::from_utf8_lossy(&std::fs::read(p).unwrap()).into_owned();
    (text(&out), text(&err))
}

/// The lines of Chromium's log that report an uncaught error or any console message from
/// `page`: the page writes nothing to the console, and Chromium logs `console.error` at INFO
/// level, so every console line of the page counts.
fn console_problems(stderr: &str, page: &Path) -> Vec<String> {
    let name = page.file_name().unwrap().to_string_lossy().into_owned();
    stderr
        .lines()
        .filter(|l| l.contains("Uncaught") || (l.contains("CONSOLE") && l.contains(&name)))
        .map(String::from)
        .collect()
}

/// The `data-*` attributes of the dumped DOM's `<body>` tag.
fn body_tag(dom: &str) -> &str {
    let start = dom.find("<body").expect("the dumped DOM has a <body>");
    let end = start + dom[start..].find('>').unwrap();
    &dom[start..=end]
}

/// The number of distinct colours inside the bounding box of the 3D view's background pixels
/// in the PNG at `path`, or 0 when the background does not appear.
fn view_colours(path: &Path) -> usize {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    assert!(
        channels >= 3,
        "screenshot colour type {:?}",
        info.color_type
    );
    let pixel = |x: usize, y: usize| {
        let i = (y * info.width as usize + x) * channels;
        [buf[i], buf[i + 1], buf[i + 2]]
    };
    let (w, h) = (info.width as usize, info.height as usize);
    let near = |p: [u8; 3]| (0..3).all(|k| p[k].abs_diff(VIEW_BACKGROUND[k]) <= 2);
    let hits: Vec<(usize, usize)> = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .filter(|&(x, y)| near(pixel(x, y)))
        .collect();
    let (Some(x0), Some(x1)) = (
        hits.iter().map(|p| p.0).min(),
        hits.iter().map(|p| p.0).max(),
    ) else {
        return 0;
    };
    let (y0, y1) = (hits[0].1, hits[hits.len() - 1].1);
    let colours: BTreeSet<[u8; 3]> = (y0..=y1)
        .flat_map(|y| (x0..=x1).map(move |x| (x, y)))
        .map(|(x, y)| pixel(x, y))
        .collect();
    colours.len()
}

#[test]
fn every_json_trace_has_a_self_contained_page() {
    let dir = traces();
    let mut jsons = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "json") {
            jsons += 1;
            let html = std::fs::read_to_string(path.with_extension("html"))
                .unwrap_or_else(|e| panic!("no page beside {}: {e}", path.display()));
            assert!(html.starts_with("<!DOCTYPE html>"), "{}", path.display());
            assert!(
                !html.contains("http://") && !html.contains("https://"),
                "the page loads nothing from the network"
            );
            assert!(html.contains(r#"<script type="application/json" id="data">"#));
        }
    }
    assert_eq!(jsons, 4, "one trace per valve test placement");
}

#[test]
fn a_trace_page_plays_in_headless_chromium() {
    let Some(browser) = browser() else { return };
    let page = traces().join("test_a_0.html");
    let (dom, stderr) = chromium(&browser, &page, &["--dump-dom".into()]);
    let body = body_tag(&dom);
    assert!(
        body.contains(r#"data-ready="1""#),
        "first frame not drawn: {body}"
    );
    assert!(body.contains(r#"data-errors="""#), "script errors: {body}");
    assert_eq!(console_problems(&stderr, &page), Vec::<String>::new());

    let shot_dir = tempfile::tempdir().unwrap();
    let shot = shot_dir.path().join("page.png");
    let (_, stderr) = chromium(
        &browser,
        &page,
        &[
            format!("--screenshot={}", shot.display()),
            "--window-size=1000,800".into(),
        ],
    );
    assert_eq!(console_problems(&stderr, &page), Vec::<String>::new());
    let colours = view_colours(&shot);
    assert!(
        colours > 50,
        "the 3D view has {colours} distinct colours: blank or missing"
    );
}

/// The checks above can fail: a page whose data lacks its frames throws, and both the page's
/// own record and Chromium's log report it.
#[test]
fn the_browser_checks_see_a_broken_page() {
    let Some(browser) = browser() else { return };
    let html = std::fs::read_to_string(traces().join("test_a_0.html")).unwrap();
    assert!(html.contains(r#""frames":"#));
    let dir = tempfile::tempdir().unwrap();
    let page = dir.path().join("broken.html");
    std::fs::write(&page, html.replacen(r#""frames":"#, r#""no_frames":"#, 1)).unwrap();
    let (dom, stderr) = chromium(&browser, &page, &["--dump-dom".into()]);
    let body = body_tag(&dom);
    assert!(body.contains("TypeError"), "{body}");
    assert!(!body.contains(r#"data-ready="1""#), "{body}");
    assert!(
        console_problems(&stderr, &page)
            .iter()
            .any(|l| l.contains("Uncaught")),
        "Chromium's log: {stderr}"
    );
}
