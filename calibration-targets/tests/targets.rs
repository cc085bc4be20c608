//! The generated SVGs read back: paper size, square sizes and counts, the
//! floor target's colours in the world frame of docs/design.md, across both
//! sheets.

#![expect(clippy::unwrap_used, reason = "test fixtures")]

use std::process::Command;

fn run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_mimikry-targets"))
        .args(args)
        .output()
        .unwrap()
}

/// The attribute `name` of an SVG element's text.
fn attr(element: &str, name: &str) -> f64 {
    let key = format!(" {name}=\"");
    let start = element.find(&key).unwrap() + key.len();
    let end = start + element[start..].find('"').unwrap();
    element[start..end].trim_end_matches("mm").parse().unwrap()
}

fn elements<'a>(svg: &'a str, tag_and_class: &str) -> Vec<&'a str> {
    svg.lines()
        .filter(|l| l.starts_with(tag_and_class))
        .collect()
}

#[test]
fn the_floor_target_is_12_by_9_squares_of_121_mm_on_two_a0_sheets() {
    let dir = tempfile::tempdir().unwrap();
    let out = run(&["floor", "--out", dir.path().to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut black = std::collections::BTreeSet::new();
    for sheet in 0..2 {
        let svg = std::fs::read_to_string(
            dir.path()
                .join(format!("floor-target-sheet{}.svg", sheet + 1)),
        )
        .unwrap();
        let root = elements(&svg, "<svg ")[0];
        assert_eq!((attr(root, "width"), attr(root, "height")), (841.0, 1189.0));
        assert!(svg.contains("--board 11x8 --square-mm 121"));
        let squares = elements(&svg, "<rect class=\"black\"");
        assert_eq!(squares.len(), 27, "sheet {}", sheet + 1);
        let left = (841.0 - 6.0 * 121.0) / 2.0;
        let top = (1189.0 - 9.0 * 121.0) / 2.0;
        for sq in squares {
            assert_eq!((attr(sq, "width"), attr(sq, "height")), (121.0, 121.0));
            let k = (attr(sq, "x") - left) / 121.0;
            let row_from_top = (attr(sq, "y") - top) / 121.0;
            assert!(
                (k - k.round()).abs() < 1e-6 && (row_from_top - row_from_top.round()).abs() < 1e-6
            );
            // World square (c, r): between inner corners (c, r) and (c+1, r+1).
            let c = -1 + 6 * sheet + k.round() as i32;
            let r = 7 - row_from_top.round() as i32;
            assert!((-1..=10).contains(&c) && (-1..=7).contains(&r));
            black.insert((c, r));
        }
        // The join edge has a tick at each of the 10 square boundaries.
        assert_eq!(elements(&svg, "<line class=\"tick\"").len(), 10);
        if sheet == 0 {
            // The origin mark sits on inner corner (0, 0).
            let o = elements(&svg, "<circle class=\"origin\"")[0];
            assert!((attr(o, "cx") - (left + 121.0)).abs() < 1e-6);
            assert!((attr(o, "cy") - (top + 8.0 * 121.0)).abs() < 1e-6);
        }
    }
    assert_eq!(black.len(), 54);
    for c in -1..=10 {
        for r in -1..=7 {
            assert_eq!(
                black.contains(&(c, r)),
                (c + r).rem_euclid(2) == 0,
                "square ({c}, {r})"
            );
        }
    }
    // docs/design.md: black between corners (0,0) and (1,1); outer corner squares
    // black at the origin's end, white at the far end of the long side.
    assert!(black.contains(&(0, 0)) && black.contains(&(-1, -1)) && black.contains(&(-1, 7)));
    assert!(!black.contains(&(10, -1)) && !black.contains(&(10, 7)));
}

#[test]
fn the_intrinsic_board_has_its_options_and_refuses_what_does_not_fit() {
    let dir = tempfile::tempdir().unwrap();
    let out = run(&[
        "intrinsic",
        "--board",
        "8x5",
        "--square-mm",
        "25",
        "--paper",
        "A4",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let svg = std::fs::read_to_string(dir.path().join("intrinsic-board-8x5-25mm-A4.svg")).unwrap();
    let root = elements(&svg, "<svg ")[0];
    // 9 x 6 squares: wider than tall, so A4 landscape.
    assert_eq!((attr(root, "width"), attr(root, "height")), (297.0, 210.0));
    let squares = elements(&svg, "<rect class=\"black\"");
    assert_eq!(squares.len(), 27);
    for sq in &squares {
        assert_eq!((attr(sq, "width"), attr(sq, "height")), (25.0, 25.0));
    }
    assert!(svg.contains("spotter calibrate-intrinsics --board 8x5 --square-mm 25"));
    for (args, needle) in [
        (vec!["intrinsic", "--square-mm", "60"], "does not fit on A4"),
        (vec!["intrinsic", "--paper", "B5"], "unknown paper"),
        (vec!["intrinsic", "--board", "8by5"], "COLSxROWS"),
    ] {
        let out = run(&args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(
            stderr.contains(needle) && stderr.trim().lines().count() == 1,
            "{stderr}"
        );
    }
}
