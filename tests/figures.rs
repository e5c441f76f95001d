//! `farm plot` and `farm report --stats/--html` on a fixture store made by real tiny runs
//! (APPO and PPO on the easy and hard AUV site, three seeds each).

mod common;

use resvg::{tiny_skia, usvg};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// `farm ARGS`, which must succeed; its stdout.
fn farm(args: &[&str]) -> String {
    String::from_utf8(common::farm_ok(args).stdout).unwrap()
}

/// The groups as the legends and tables name them: the algorithm, then the difficulty.
const GROUPS: [&str; 4] = ["APPO, easy", "APPO, hard", "PPO, easy", "PPO, hard"];

/// The fixture store, built once per test binary by `farm run`. Every test of the binary
/// reads it and a static is never dropped, so it stays in cargo's scratch space
/// (`target/tmp`), replaced by the next run, rather than in the system's temp dir.
fn fixture() -> &'static Path {
    static STORE: OnceLock<PathBuf> = OnceLock::new();
    STORE.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("farm-figures-fixture");
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let manifest = dir.join("fixture.json");
        std::fs::write(
            &manifest,
            r#"{"name": "fixture", "description": "tiny AUV sweep for the figure tests",
                "base": {"algorithm": "appo", "env": {"kind": "auv", "max_episode_steps": 200},
                         "budget": {"episodes": 40},
                         "ppo": {"hidden": [16, 16], "num_envs": 2, "rollout": {"steps": 128}, "minibatch_size": 64},
                         "appo": {"arms": [0.1, 0.2, 0.3], "eval_episodes": 2}},
                "grid": {"env.difficulty": ["easy", "hard"], "seed": {"range": [0, 3]}},
                "variants": [{"name": "ppo", "set": {"algorithm": "ppo"}}]}"#,
        )
        .unwrap();
        let db = dir.join("fixture.sqlite");
        farm(&[
            "run",
            manifest.to_str().unwrap(),
            "--db",
            db.to_str().unwrap(),
            "--quiet",
        ]);
        db
    })
}

/// `farm plot --db DB --out OUT EXTRA…`, which must succeed; its stdout.
fn plot(db: &Path, out: &Path, extra: &[&str]) -> String {
    farm(
        &[
            &[
                "plot",
                "--db",
                db.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            extra,
        ]
        .concat(),
    )
}

fn dir_of(db: &Path, name: &str) -> PathBuf {
    let dir = db.parent().unwrap().join(name);
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

const FIGURES: [&str; 6] = [
    "fig3_reward_curves",
    "fig4_trajectories",
    "fig5_mean_variance",
    "bandit_pulls",
    "bandit_values",
    "diagnostics_ppo",
];

#[test]
fn plot_writes_every_figure_as_valid_svg_and_png_with_the_groups_in_the_legends() {
    let db = fixture();
    let out = dir_of(db, "figures");
    let printed = plot(db, &out, &[]);
    assert!(!printed.contains("skipped"), "{printed}");
    for name in FIGURES {
        let svg = std::fs::read_to_string(out.join("fixture").join(format!("{name}.svg")))
            .unwrap_or_else(|e| panic!("{name}.svg: {e}"));
        let tree = usvg::Tree::from_str(&svg, &usvg::Options::default())
            .unwrap_or_else(|e| panic!("{name}.svg is not valid SVG: {e}"));
        let size = tree.size().to_int_size();
        assert!(
            size.width() >= 600 && size.height() >= 200,
            "{name}: {size:?}"
        );

        let png = std::fs::read(out.join("fixture").join(format!("{name}.png"))).unwrap();
        let pixmap = tiny_skia::Pixmap::decode_png(&png)
            .unwrap_or_else(|e| panic!("{name}.png is not a PNG: {e}"));
        // Drawn at 2x the SVG's size.
        assert_eq!(
            (pixmap.width(), pixmap.height()),
            (2 * size.width(), 2 * size.height()),
            "{name}.png"
        );
        let inked = pixmap
            .pixels()
            .iter()
            .filter(|p| p.red() < 128 && p.green() < 128 && p.blue() < 128)
            .count();
        assert!(
            inked > 1000,
            "{name}.png has almost no dark ink: {inked} pixels"
        );

        let groups_shown: Vec<&str> = if name.starts_with("bandit") {
            GROUPS[..2].to_vec()
        } else {
            GROUPS.to_vec()
        };
        for group in groups_shown {
            assert!(
                svg.contains(group),
                "{name}.svg does not name group {group}"
            );
        }
    }
    let curves = std::fs::read_to_string(out.join("fixture/fig3_reward_curves.svg")).unwrap();
    assert!(curves.contains("APPO, easy (3 seeds)"));
    assert_eq!(curves.matches("<polygon").count(), 4, "one band per group");
    let pulls = std::fs::read_to_string(out.join("fixture/bandit_pulls.svg")).unwrap();
    for clip in ["ε = 0.1", "ε = 0.2", "ε = 0.3"] {
        assert!(pulls.contains(clip), "the bandit legend lacks {clip}");
    }
    let paths = std::fs::read_to_string(out.join("fixture/fig4_trajectories.svg")).unwrap();
    // Per group a panel of the last layout trained on and one never seen, three starts each.
    assert_eq!(
        paths.matches("last layout trained on (episode 39)").count(),
        4
    );
    assert_eq!(paths.matches("a layout never seen").count(), 4);
    assert_eq!(
        paths.matches("r=\"10.0\" fill=\"white\"").count(),
        24,
        "a start mark per path"
    );

    // The same store gives the same files, byte for byte.
    let again = dir_of(db, "figures-again");
    plot(db, &again, &[]);
    for name in FIGURES {
        for ext in ["svg", "png"] {
            let file = format!("fixture/{name}.{ext}");
            assert!(
                std::fs::read(out.join(&file)).unwrap()
                    == std::fs::read(again.join(&file)).unwrap(),
                "{file} differs between two plots of one store"
            );
        }
    }
}

/// `farm report --stats --format json` of `db` with `extra` flags, parsed.
fn stats_json(db: &Path, extra: &[&str]) -> Value {
    let mut args = vec![
        "report",
        "--db",
        db.to_str().unwrap(),
        "--stats",
        "--format",
        "json",
    ];
    args.extend_from_slice(extra);
    serde_json::from_str(&farm(&args)).unwrap()
}

#[test]
fn report_stats_agree_with_the_stored_summaries() {
    let db = fixture();
    let report = stats_json(db, &["--resamples", "500"]);
    let store = farm::farm::store::Store::open(db).unwrap();
    let jobs = store.jobs("fixture").unwrap();
    let groups = report["statistics"].as_array().unwrap();
    assert_eq!(groups.len(), 4);
    for g in groups {
        let label = g["group"].as_str().unwrap();
        let (algorithm, difficulty) = label.split_once(", ").unwrap();
        let scores: Vec<f64> = jobs
            .iter()
            .filter(|j| {
                j.algorithm.to_uppercase() == algorithm
                    && j.difficulty.as_deref() == Some(difficulty)
            })
            .map(|j| j.summary.as_ref().unwrap().last100_mean)
            .collect();
        assert_eq!(scores.len(), 3, "{label}");
        // The success rate gets the same treatment: mean over seeds, and the lowest seed.
        let successes: Vec<f64> = jobs
            .iter()
            .filter(|j| {
                j.algorithm.to_uppercase() == algorithm
                    && j.difficulty.as_deref() == Some(difficulty)
            })
            .map(|j| j.summary.as_ref().unwrap().success_rate)
            .collect();
        let success_mean = successes.iter().sum::<f64>() / 3.0;
        assert!(
            (g["success"].as_f64().unwrap() - success_mean).abs() < 1e-9,
            "{label}"
        );
        assert_eq!(
            g["success_min"].as_f64().unwrap(),
            successes.iter().copied().fold(f64::INFINITY, f64::min)
        );
        // The largest fall from a run's best 100-episode window to its last 100 episodes,
        // recomputed from the stored episodes.
        let drop_of = |key: &str| {
            let goals: Vec<f64> = store
                .episodes(key)
                .unwrap()
                .iter()
                .map(|e| (e.outcome == farm::env::Outcome::Goal) as u8 as f64)
                .collect();
            let window = goals.len().min(100);
            let best = goals
                .windows(window)
                .map(|w| w.iter().sum::<f64>())
                .fold(0.0, f64::max);
            let last: f64 = goals[goals.len() - window..].iter().sum();
            (best - last) / window as f64
        };
        let drop_max = jobs
            .iter()
            .filter(|j| {
                j.algorithm.to_uppercase() == algorithm
                    && j.difficulty.as_deref() == Some(difficulty)
            })
            .map(|j| drop_of(&j.key))
            .fold(0.0, f64::max);
        assert!(
            (g["success_drop_max"].as_f64().unwrap() - drop_max).abs() < 1e-12,
            "{label}"
        );
        let (low, high) = (
            g["success_low"].as_f64().unwrap(),
            g["success_high"].as_f64().unwrap(),
        );
        assert!(
            low <= success_mean + 1e-12 && success_mean <= high + 1e-12,
            "{label}"
        );
        assert_eq!(g["runs"], 3);
        assert_eq!(g["tasks"], 1);
        let mean = scores.iter().sum::<f64>() / 3.0;
        assert!((g["mean"].as_f64().unwrap() - mean).abs() < 1e-9, "{label}");
        let mut sorted = scores.clone();
        sorted.sort_by(f64::total_cmp);
        assert!(
            (g["median"].as_f64().unwrap() - sorted[1]).abs() < 1e-9,
            "{label}"
        );
        for stat in ["mean", "median", "iqm"] {
            let (low, estimate, high) = (
                g[format!("{stat}_low")].as_f64().unwrap(),
                g[stat].as_f64().unwrap(),
                g[format!("{stat}_high")].as_f64().unwrap(),
            );
            // A resample of one seed thrice has the mean (3x)/3, which may miss x by an ulp.
            let ulps = 1e-12 * sorted[0].abs().max(sorted[2].abs());
            assert!(
                sorted[0] - ulps <= low
                    && low <= estimate
                    && estimate <= high
                    && high <= sorted[2] + ulps,
                "{label} {stat}: [{low}, {high}] around {estimate}, seeds {sorted:?}"
            );
        }
    }
    // Every ordered pair once, and P(X > Y) + P(Y > X) = 1 (ties count a half each way).
    let pairs = report["improvements"].as_array().unwrap();
    assert_eq!(pairs.len(), 12);
    for p in pairs {
        let mirror = pairs
            .iter()
            .find(|q| q["x"] == p["y"] && q["y"] == p["x"])
            .unwrap();
        let sum = p["p_x_greater_y"].as_f64().unwrap() + mirror["p_x_greater_y"].as_f64().unwrap();
        assert!((sum - 1.0).abs() < 1e-12, "{p} and {mirror}");
    }

    // Grouping by algorithm makes the difficulties tasks: two groups of two tasks.
    let report = stats_json(db, &["--group-by", "algorithm", "--resamples", "200"]);
    let groups = report["statistics"].as_array().unwrap();
    assert_eq!(groups.len(), 2);
    assert!(groups.iter().all(|g| g["tasks"] == 2 && g["runs"] == 6));
}

/// The HTML page of the fixture store, written once.
fn html_report(db: &Path) -> PathBuf {
    let path = db.parent().unwrap().join("report.html");
    if !path.exists() {
        farm(&[
            "report",
            "--db",
            db.to_str().unwrap(),
            "--html",
            path.to_str().unwrap(),
            "--resamples",
            "200",
        ]);
    }
    path
}

#[test]
fn the_html_report_is_one_self_contained_page_with_every_figure() {
    let page = std::fs::read_to_string(html_report(fixture())).unwrap();
    assert_eq!(page.matches("<figure").count(), FIGURES.len());
    assert!(page.contains(&format!("data-figures=\"{}\"", FIGURES.len())));
    assert!(
        page.contains("tiny AUV sweep for the figure tests"),
        "manifest missing"
    );
    assert!(page.contains("Probability of improvement"));
    for group in GROUPS {
        assert!(page.contains(group), "{group} missing");
    }
    // Headers in words, not the store's column names; variances as "1.47 M".
    for (plain, internal) in [
        ("<th>last-100 return</th>", "<th>last100_mean</th>"),
        ("<th>last-100 variance</th>", "<th>last100_var</th>"),
        ("<th>evaluation steps</th>", "<th>eval_steps</th>"),
    ] {
        assert!(page.contains(plain) && !page.contains(internal), "{plain}");
    }
    assert!(page.contains(" M</td>"), "variances in millions");
    // P(X > Y) once per pair: no row is another's mirror.
    let section = page
        .split("Probability of improvement")
        .nth(1)
        .and_then(|s| s.split("</table>").next())
        .unwrap();
    let pairs: Vec<(String, String)> = section
        .split("<tr><td>")
        .skip(1)
        .map(|row| {
            let cells: Vec<&str> = row.split("</td><td>").collect();
            (cells[0].to_string(), cells[1].to_string())
        })
        .collect();
    assert!(!pairs.is_empty());
    for (x, y) in &pairs {
        assert!(
            !pairs.contains(&(y.clone(), x.clone())),
            "{x} against {y} is listed both ways"
        );
    }
    // Nothing is fetched: no external scripts, styles, images or fonts.
    for reference in ["src=\"http", "href=\"http", "<link", "url(http"] {
        assert!(!page.contains(reference), "the page loads {reference}");
    }
}

/// Needs Chromium (Debian's `chromium`): `scripts/test.sh` installs it and runs this.
#[test]
#[ignore = "needs Chromium; run by scripts/test.sh"]
fn the_html_report_renders_in_headless_chromium_without_errors() {
    let page = html_report(fixture());
    let browser = std::env::var("FARM_CHROMIUM").unwrap_or_else(|_| "chromium".into());
    let profile = page.parent().unwrap().join("chromium-profile");
    let artefacts = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/artefacts");
    std::fs::create_dir_all(&artefacts).unwrap();
    let screenshot = artefacts.join("report.png");
    let _ = std::fs::remove_file(&screenshot);
    let chromium = |extra: &[String]| {
        let output = Command::new(&browser)
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-quic",
                "--no-first-run",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--hide-scrollbars",
                "--virtual-time-budget=10000",
                &format!("--user-data-dir={}", profile.display()),
            ])
            .args(extra)
            .arg(format!("file://{}", page.display()))
            .output()
            .unwrap_or_else(|e| panic!("cannot start {browser}: {e} (set FARM_CHROMIUM)"));
        assert!(
            output.status.success(),
            "{browser} failed: {}",
            String::from_utf8_lossy(&output.stderr)
        );
        output
    };
    let dom = String::from_utf8(chromium(&["--dump-dom".into()]).stdout).unwrap();
    assert!(
        dom.contains("data-rendered=\"ok\""),
        "the page's own check did not pass: {}",
        dom.lines()
            .find(|l| l.contains("data-rendered"))
            .unwrap_or("no <body data-rendered> at all")
    );
    chromium(&[
        format!("--screenshot={}", screenshot.display()),
        "--window-size=1500,2400".into(),
    ]);
    let shot = tiny_skia::Pixmap::decode_png(&std::fs::read(&screenshot).unwrap()).unwrap();
    assert_eq!((shot.width(), shot.height()), (1500, 2400));
    let distinct: std::collections::BTreeSet<[u8; 3]> = shot
        .pixels()
        .iter()
        .map(|p| [p.red(), p.green(), p.blue()])
        .collect();
    assert!(distinct.len() > 50, "the screenshot is nearly blank");
}

#[test]
fn png_text_is_drawn_with_the_bundled_font_and_intervals_carry_their_confidence() {
    // A document of nothing but text: with no usable font resvg would draw nothing.
    let svg = r#"<svg xmlns="http://www.w3.org/2000/svg" width="200" height="40" font-family="DejaVu Sans, sans-serif"><text x="4" y="28" font-size="24">appo · ε</text></svg>"#;
    let pixmap = tiny_skia::Pixmap::decode_png(&farm::plot::png::render(svg).unwrap()).unwrap();
    let inked = pixmap.pixels().iter().filter(|p| p.alpha() > 128).count();
    assert!(inked > 200, "text drew {inked} pixels");

    let db = fixture();
    let out = dir_of(db, "figures-90");
    plot(db, &out, &["--confidence", "0.9"]);
    let curves = std::fs::read_to_string(out.join("fixture/fig3_reward_curves.svg")).unwrap();
    assert!(
        curves.contains("90 % bootstrap band"),
        "the band is labelled with another confidence"
    );
}

/// The bandit strips' update axis: the tick labelled v sits where update v's strip
/// starts. The axis used to be laid out on a range widened to round ticks (0–300 for
/// 269 updates) while the strips filled the true one, so every update read off the
/// axis was ~11 % too high.
#[test]
fn the_bandit_axis_ticks_sit_where_their_updates_strips_start() {
    use farm::plot::bandit::{BanditRun, render_pulls};
    let updates = 269;
    let runs = [BanditRun {
        group: "APPO".into(),
        seed: 0,
        // A strip starting at each multiple of 50, so the ticks can be checked on it.
        pulled: (0..updates)
            .map(|u| if (u / 50) % 2 == 0 { 0.1 } else { 0.2 })
            .collect(),
        clips: vec![0.1, 0.2],
        final_values: vec![Some(1.0), Some(2.0)],
    }];
    let svg = render_pulls("pulls", &runs);
    let number = |text: &str, attribute: &str| -> f64 {
        let start = text.find(&format!("{attribute}=\"")).unwrap() + attribute.len() + 2;
        text[start..].split('"').next().unwrap().parse().unwrap()
    };
    // Strip starts: each rect's x with its first update from its tooltip.
    let mut starts = std::collections::HashMap::new();
    for rect in svg.split("<rect").skip(1) {
        if let Some(title) = rect.split("<title>updates ").nth(1) {
            let first: u64 = title.split('–').next().unwrap().parse().unwrap();
            starts.insert(first, number(rect, "x"));
        }
    }
    let mut checked = 0;
    for text in svg.split("<text").skip(1) {
        let label = text.split('>').nth(1).unwrap().split('<').next().unwrap();
        let Ok(v) = label.parse::<u64>() else {
            continue;
        };
        if let Some(&x) = starts.get(&v) {
            // Text positions are written to 0.1 px, rects to 0.01 px.
            assert!((number(text, "x") - x).abs() < 0.06, "tick {v}: {text}");
            checked += 1;
        }
    }
    assert!(
        checked >= 4,
        "ticks 0, 50, 100, 150, 200, 250 on strip starts: {checked}"
    );
}

/// Fig. 5 says what its marks are, writes large ticks as "1.0 M" (it printed 1000000
/// into its axis label), and names every bar on the axis, not by colour alone.
#[test]
fn fig5_names_its_bars_and_marks_and_writes_large_ticks_short() {
    use farm::plot::bars::{BarGroup, render};
    let groups = [
        BarGroup {
            label: "APPO, 9 arms".into(),
            means: vec![1400.0, 1500.0, 1450.0],
            variances: vec![1.2e6, 1.6e6, 1.4e6],
        },
        BarGroup {
            label: "PPO, ε = 0.2".into(),
            means: vec![1600.0, 1550.0, 1650.0],
            variances: vec![0.9e6, 1.1e6, 1.0e6],
        },
    ];
    let svg = render(
        "Fig. 5",
        &groups,
        &farm::report::stats::Bootstrap::default(),
    );
    assert!(
        svg.contains("whisker: its 95 % bootstrap interval"),
        "{svg}"
    );
    assert!(svg.contains("dots: seeds"));
    assert!(!svg.contains(">1000000<") && svg.contains(" M<"), "{svg}");
    // Under each bar (tick size, centred), broken after the comma, beside the legend's
    // entries.
    for label in ["APPO,", "9 arms", "PPO,", "ε = 0.2"] {
        assert!(
            svg.contains(&format!(
                "font-size=\"15\" text-anchor=\"middle\" fill=\"#222\">{label}<"
            )),
            "{label}: {svg}"
        );
    }
}

/// Fig. 3's curves start where the moving average is over a full window (its first
/// points averaged one, two, … episodes: a spike at episode 0).
#[test]
fn fig3_starts_at_the_first_full_moving_average_window() {
    use farm::plot::curves::{CurveGroup, CurveOptions, render};
    let runs: Vec<Vec<f64>> = (0..3)
        .map(|s| (0..200).map(|e| (e * (s + 1)) as f64).collect())
        .collect();
    let groups = [CurveGroup {
        label: "APPO".into(),
        runs,
    }];
    let options = CurveOptions {
        smoothing: 20,
        max_points: 1000,
        ..CurveOptions::default()
    };
    let svg = render("Fig. 3", &groups, &options);
    let line = svg.split("<polyline points=\"").nth(1).unwrap();
    let points: Vec<(f64, f64)> = line
        .split('"')
        .next()
        .unwrap()
        .split_whitespace()
        .map(|p| {
            let (x, y) = p.split_once(',').unwrap();
            (x.parse().unwrap(), y.parse().unwrap())
        })
        .collect();
    // 200 episodes, window 20: the points are episodes 20..=200 (1-based), 181 of them.
    assert_eq!(points.len(), 181, "{}", &line[..200]);
    assert!(svg.contains("moving average over 20 episodes"));
}

/// At 10,000 runs a group's per-seed dots become a box and whisker: the figure (and the
/// HTML page that embeds it) stays small, and says so.
#[test]
fn fig5_aggregates_its_dots_beyond_a_few_hundred_runs() {
    use farm::plot::bars::{BarGroup, render};
    let runs = 10_000;
    let group = |label: &str, shift: f64| BarGroup {
        label: label.into(),
        means: (0..runs).map(|i| shift + (i % 997) as f64).collect(),
        variances: (0..runs).map(|i| 1e5 + (i % 991) as f64 * 1e3).collect(),
    };
    let svg = render(
        "Fig. 5",
        &[group("APPO", 1000.0), group("PPO", 1200.0)],
        &farm::report::stats::Bootstrap::default(),
    );
    assert!(svg.contains("box: seeds' quartiles"), "{svg}");
    assert!(svg.matches("<circle").count() == 0);
    assert!(svg.len() < 50_000, "{} bytes", svg.len());
}

/// The obstacles (cx, cy, r in pixels) of each panel of a Fig. 4 SVG, with the panel's
/// heading.
fn fig4_panels(svg: &str) -> Vec<(String, Vec<String>)> {
    svg.split("<g transform=")
        .skip(1)
        .map(|panel| {
            // The panel's two heading lines: group and seed, then the layout.
            let title = panel
                .split("<text")
                .skip(1)
                .take(2)
                .filter_map(|t| t.split('>').nth(1)?.split('<').next())
                .collect::<Vec<_>>()
                .join(" · ");
            let obstacles = panel
                .lines()
                .filter(|l| l.contains("fill=\"#6c757d\" stroke=\"#343a40\""))
                .map(|l| l.split(" fill=").next().unwrap().to_string())
                .collect();
            (title, obstacles)
        })
        .collect()
}

/// Fig. 4 shows each difficulty on its own layouts: seed 0 of APPO and of PPO share the
/// easy site (one layout all run), hard's last training episode (39, a redraw every 10)
/// is another, and every layout never seen differs from the trained one.
#[test]
fn fig4_panels_are_each_difficultys_own_layouts() {
    let db = fixture();
    let out = dir_of(db, "figures-fig4");
    plot(db, &out, &[]);
    let svg = std::fs::read_to_string(out.join("fixture/fig4_trajectories.svg")).unwrap();
    let panels = fig4_panels(&svg);
    assert_eq!(panels.len(), 8, "{panels:?}");
    let find = |group: &str, layout: &str| {
        panels
            .iter()
            .find(|(title, _)| title.starts_with(group) && title.contains(layout))
            .unwrap_or_else(|| panic!("no {group} panel of the {layout}: {panels:?}"))
            .1
            .clone()
    };
    for group in GROUPS {
        let (trained, unseen) = (find(group, "trained"), find(group, "never seen"));
        assert!(!trained.is_empty() && !unseen.is_empty(), "{group}");
        assert_ne!(trained, unseen, "{group}");
    }
    assert_eq!(find("APPO, easy", "trained"), find("PPO, easy", "trained"));
    assert_eq!(find("APPO, hard", "trained"), find("PPO, hard", "trained"));
    assert_ne!(find("APPO, easy", "trained"), find("APPO, hard", "trained"));
}

/// Fig. 4 gives each path's length, and a policy that never moved (the medium panel
/// once: path length 0 over 2000 steps, drawn as nothing) is captioned as such.
#[test]
fn fig4_captions_a_policy_that_never_moved() {
    use farm::algo::trajectory::{Site, TrajectoryRecord};
    use farm::plot::trajectories::{TrajectoryPanel, render};
    let site = Site {
        size: [40.0, 40.0],
        obstacles: Vec::new(),
        l_safe: 1.6,
        l_max: 2.5,
        start: [5.0, 5.0, 0.0],
        targets: vec![[30.0, 30.0]],
    };
    let panel = |group: &str, path: Vec<[f64; 2]>, outcome| TrajectoryPanel {
        group: group.into(),
        seed: 0,
        layout: "layout 0".into(),
        trajectories: vec![TrajectoryRecord {
            layout: 0,
            site: site.clone(),
            path,
            outcome,
            episode_return: -400.0,
            targets_reached: 0,
        }],
    };
    let still = vec![[5.0, 5.0]; 2001];
    let moving = vec![[5.0, 5.0], [8.0, 9.0], [8.0, 19.0]];
    let svg = render(
        "Fig. 4",
        &[
            panel("APPO, medium", still, farm::env::Outcome::Timeout),
            panel("APPO, easy", moving, farm::env::Outcome::Collision),
        ],
    );
    assert!(svg.contains("never moved (2000 steps)"), "{svg}");
    assert!(svg.contains("path 15.0 m"), "{svg}");
}

/// `--fig3-panels` draws the paper's layout: one captioned panel per sweep named, in
/// order, each with its own groups' bands and legend; a sweep not in the store is refused.
#[test]
fn fig3_panels_draw_one_panel_per_sweep_in_order() {
    let db = fixture();
    let out = dir_of(db, "figures-panels");
    let args = |sweeps: &str| {
        vec![
            "plot".to_string(),
            "--db".into(),
            db.to_str().unwrap().into(),
            "--out".into(),
            out.to_str().unwrap().into(),
            "--sweep".into(),
            "fixture".into(),
            "--fig3-panels".into(),
            sweeps.into(),
        ]
    };
    let printed = farm(
        &args("fixture,fixture")
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(printed.contains("fig3_panels.svg"), "{printed}");
    let svg = std::fs::read_to_string(out.join("fig3_panels.svg")).unwrap();
    let a = svg
        .find("(a) by algorithm and difficulty")
        .expect("panel (a)");
    let b = svg
        .find("(b) by algorithm and difficulty")
        .expect("panel (b)");
    assert!(a < b);
    assert_eq!(
        svg.matches("<polygon").count(),
        2 * GROUPS.len(),
        "a band per group and panel"
    );
    for group in GROUPS {
        assert_eq!(
            svg.matches(&format!(">{group} (3 seeds)<")).count(),
            2,
            "{group}"
        );
    }
    let refused = Command::new(env!("CARGO_BIN_EXE_farm"))
        .args(args("fixture,nonesuch"))
        .output()
        .unwrap();
    assert_eq!(refused.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("no sweep nonesuch"));
}

/// Every figure `farm plot` draws, its panels figure too, read as a printed page would be:
/// no text cut by the canvas, no two texts overlapping, nothing under 8 pt at the width
/// the figure is meant for (`plot::print_width`), measured with the bundled font.
#[test]
fn every_figure_has_readable_text_at_print_size() {
    let db = fixture();
    let out = dir_of(db, "figures-text");
    plot(db, &out, &[]);
    plot(
        db,
        &out,
        &[
            "--sweep",
            "fixture",
            "--fig3-panels",
            "fixture,fixture,fixture",
        ],
    );
    // Two groups (the difficulties): Fig. 4 in one row as well.
    let by_difficulty = dir_of(db, "figures-text-row");
    plot(db, &by_difficulty, &["--group-by", "env.difficulty"]);
    assert!(by_difficulty.join("fixture/fig4_row.svg").exists());
    let mut svgs: Vec<PathBuf> = Vec::new();
    let mut stack = vec![out.clone(), by_difficulty];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "svg") {
                svgs.push(path);
            }
        }
    }
    svgs.sort();
    assert!(svgs.len() > FIGURES.len(), "{svgs:?}");
    let mut problems = Vec::new();
    for path in &svgs {
        let name = path.file_stem().unwrap().to_str().unwrap();
        let svg = std::fs::read_to_string(path).unwrap();
        let width = farm::plot::print_width(name);
        for problem in farm::plot::png::text_problems(&svg, width).unwrap() {
            problems.push(format!("{name}: {problem}"));
        }
    }
    assert!(
        problems.is_empty(),
        "{} problems:\n{}",
        problems.len(),
        problems.join("\n")
    );
}

/// `--fig3-panels` puts the paper's panel layout on the page, first in its sweep's
/// section; a first panel with no section on the page is refused.
#[test]
fn the_html_report_can_hold_the_fig3_panels() {
    let db = fixture();
    let path = db.parent().unwrap().join("report-panels.html");
    farm(&[
        "report",
        "--db",
        db.to_str().unwrap(),
        "--html",
        path.to_str().unwrap(),
        "--resamples",
        "200",
        "--fig3-panels",
        "fixture,fixture",
    ]);
    let page = std::fs::read_to_string(&path).unwrap();
    assert_eq!(page.matches("<figure").count(), FIGURES.len() + 1);
    assert!(page.contains("(a) by "), "the panels' captions");
    let output = common::farm_output(&[
        "report",
        "--db",
        db.to_str().unwrap(),
        "--html",
        path.to_str().unwrap(),
        "--fig3-panels",
        "nosuch",
    ]);
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("no sweep nosuch"));
}
