//! The `mimic` binary's command line: bad input fails in one clear line,
//! before any window opens.

use std::process::Command;

fn mimic(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_mimic"))
        .args(args)
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .expect("the mimic runs")
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

#[test]
fn print_default_config_is_a_config_the_mimic_accepts() {
    let o = mimic(&["print-default-config"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).expect("utf-8");
    assert!(
        text.contains("[network]") && text.contains("mixamorig:Hips"),
        "{text}"
    );
    mimic::config::MimicConfig::parse("printed", &text).expect("it parses");
}

#[test]
fn bad_input_fails_in_one_line_naming_what_is_wrong() {
    let dir = tempfile::tempdir().expect("a directory");
    let cfg = dir.path().join("m.toml");
    std::fs::write(&cfg, "[view]\nrig = \"fancy\"\n").expect("write");
    let cfg = cfg.to_str().expect("utf-8 path");
    let missing = dir.path().join("none.mrec");
    let missing = missing.to_str().expect("utf-8 path");
    for (args, needle) in [
        (vec!["--config", cfg], "m.toml"),
        (
            vec!["--config", "/nonexistent/m.toml"],
            "/nonexistent/m.toml",
        ),
        (vec!["--replay", missing], "none.mrec"),
        (vec!["--beholder", "localhost:7003"], "--beholder"),
        (vec!["--screenshot", "shot.jpg"], ".png"),
    ] {
        let o = mimic(&args);
        let err = stderr(&o);
        assert!(!o.status.success(), "{args:?} succeeded");
        let line = err
            .lines()
            .find(|l| l.starts_with("mimic: "))
            .unwrap_or_default();
        assert!(line.contains(needle), "{args:?}: {err}");
    }
}
