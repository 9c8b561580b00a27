//! What the viewer's keys, mouse and scripts do, independent of any window: [`Action`]s, the key
//! map, the help text, and the `--script` format (one step per line), so the bookkeeping is tested
//! without a display.
//!
//! Script lines (blank lines and `#` comments ignored):
//! `key K` (K as on the keyboard: `1`–`6`, `[`, `]`, `,`, `.`, `e`, `i`, `l`, `p`, `s`, `r`, `h`, `esc`),
//! `drag DX DY` (pixels, as a mouse drag), `wheel N` (notches), `resize W H` (asks the window system
//! for that inner size and waits for it), `wait MS`, `touch PATH` (writes the window's X11 id, or 0,
//! to PATH once everything before it is on screen), `quit`.

use crate::render::Method;
use std::path::PathBuf;

/// One thing the user (or a script) asks for.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Choose the method at this index of [`Method::NAMES`].
    Method(usize),
    /// Move the error model's setting (target RMS or tolerance) up (`true`) or down one step.
    Tolerance(bool),
    /// Switch between the optical error model and the paper's rule.
    ToggleErrorModel,
    /// The next (`true`) or previous time step of a 4-D volume.
    TimeStep(bool),
    ToggleImportance,
    ToggleShading,
    TogglePerspective,
    Save,
    Reference,
    Help,
    Quit,
    /// Orbit by a drag of this many pixels.
    Orbit(f32, f32),
    /// Zoom by this many wheel notches.
    Zoom(f32),
}

/// Script-only steps.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    Do(Action),
    Wait(u64),
    Touch(PathBuf),
    Resize(u32, u32),
}

/// The paper rule's tolerance ladder `[`/`]` move along (fractions of σ).
pub const TOLERANCES: [f32; 8] = [0.0, 0.01, 0.03, 0.1, 0.15, 0.3, 0.7, 1.0];

/// The optical model's ladder of target image RMS.
pub const MAX_ERRORS: [f32; 7] = [0.0, 0.001, 0.003, 0.01, 0.03, 0.1, 0.3];

/// The next value up or down `ladder` (ascending, from 0) from `t`.
pub fn step_ladder(ladder: &[f32], t: f32, up: bool) -> f32 {
    if up {
        ladder.iter().copied().find(|&x| x > t + 1e-6).unwrap_or(t)
    } else {
        ladder.iter().rev().copied().find(|&x| x < t - 1e-6).unwrap_or(0.0)
    }
}

/// A key (as text: a character, or `esc`) to its action.
pub fn key(k: &str) -> Option<Action> {
    Some(match k.to_ascii_lowercase().as_str() {
        d @ ("1" | "2" | "3" | "4" | "5" | "6") => Action::Method(d.parse::<usize>().expect("a digit") - 1),
        "[" => Action::Tolerance(false),
        "]" => Action::Tolerance(true),
        "e" => Action::ToggleErrorModel,
        "," => Action::TimeStep(false),
        "." => Action::TimeStep(true),
        "i" => Action::ToggleImportance,
        "l" => Action::ToggleShading,
        "p" => Action::TogglePerspective,
        "s" => Action::Save,
        "r" => Action::Reference,
        "h" => Action::Help,
        "esc" | "escape" => Action::Quit,
        _ => return None,
    })
}

/// The controls, for `H` and `--help`.
pub fn help() -> String {
    let methods: Vec<String> = Method::NAMES.iter().enumerate().map(|(i, m)| format!("{} {m}", i + 1)).collect();
    format!(
        "mouse drag: orbit   wheel: zoom   {}\n\
         [ / ]: lower / raise the target RMS ({:?}) or, under the paper's rule, the tolerance ({:?})\n\
         E: optical error model / the paper's rule   , / .: previous / next time step\n\
         I: importance on/off   L: shading on/off\n\
         P: perspective/orthographic   S: save the framebuffer (PNG + EXR) and its scene (TOML)\n\
         R: render the zero-error CPU reference for this view and show RMS/max against it\n\
         H: this help   Esc: quit",
        methods.join("   "),
        MAX_ERRORS,
        TOLERANCES
    )
}

/// Parses a script; errors name the line.
pub fn parse_script(text: &str) -> Result<Vec<Step>, String> {
    let mut steps = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let bad = || format!("script line {}: cannot read '{line}'", n + 1);
        let words: Vec<&str> = line.split_whitespace().collect();
        let num = |i: usize| words.get(i).and_then(|w| w.parse::<f32>().ok()).filter(|v| v.is_finite());
        let step = match words[0] {
            "key" if words.len() == 2 => Step::Do(key(words[1]).ok_or_else(bad)?),
            "drag" if words.len() == 3 => Step::Do(Action::Orbit(num(1).ok_or_else(bad)?, num(2).ok_or_else(bad)?)),
            "wheel" if words.len() == 2 => Step::Do(Action::Zoom(num(1).ok_or_else(bad)?)),
            "wait" if words.len() == 2 => Step::Wait(words[1].parse().map_err(|_| bad())?),
            "touch" if words.len() == 2 => Step::Touch(PathBuf::from(words[1])),
            "resize" if words.len() == 3 => {
                let size = |i: usize| words[i].parse::<u32>().ok().filter(|v| (1..=16384).contains(v));
                Step::Resize(size(1).ok_or_else(bad)?, size(2).ok_or_else(bad)?)
            }
            "quit" if words.len() == 1 => Step::Do(Action::Quit),
            _ => return Err(bad()),
        };
        steps.push(step);
    }
    Ok(steps)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_cover_every_method_and_control() {
        for (i, _) in Method::NAMES.iter().enumerate() {
            assert_eq!(key(&(i + 1).to_string()), Some(Action::Method(i)));
        }
        assert_eq!(key("]"), Some(Action::Tolerance(true)));
        assert_eq!(key("I"), Some(Action::ToggleImportance));
        assert_eq!(key("esc"), Some(Action::Quit));
        assert_eq!(key("7"), None);
        assert!(help().contains("6 slicing") && help().contains("Esc"));
    }

    #[test]
    fn tolerance_ladder_steps_and_stops_at_the_ends() {
        assert_eq!(step_ladder(&TOLERANCES, 0.0, true), 0.01);
        assert_eq!(step_ladder(&TOLERANCES, 0.1, true), 0.15);
        assert_eq!(step_ladder(&TOLERANCES, 0.12, false), 0.1);
        assert_eq!(step_ladder(&TOLERANCES, 1.0, true), 1.0);
        assert_eq!(step_ladder(&TOLERANCES, 0.0, false), 0.0);
        assert_eq!(step_ladder(&MAX_ERRORS, 0.0, true), 0.001);
        assert_eq!(step_ladder(&MAX_ERRORS, 0.003, false), 0.001);
        assert_eq!((key(","), key(".")), (Some(Action::TimeStep(false)), Some(Action::TimeStep(true))));
    }

    #[test]
    fn scripts_parse_and_bad_lines_are_named() {
        let s =
            parse_script("# a test\nkey 4\ndrag 10 -5\nwheel 2\nwait 100\ntouch /tmp/x\nresize 64 48\nquit\n").unwrap();
        assert_eq!(
            s,
            vec![
                Step::Do(Action::Method(3)),
                Step::Do(Action::Orbit(10.0, -5.0)),
                Step::Do(Action::Zoom(2.0)),
                Step::Wait(100),
                Step::Touch(PathBuf::from("/tmp/x")),
                Step::Resize(64, 48),
                Step::Do(Action::Quit),
            ]
        );
        assert_eq!(parse_script("key 4\nkey 9").unwrap_err(), "script line 2: cannot read 'key 9'");
        assert!(parse_script("drag 1").is_err() && parse_script("wait soon").is_err());
        assert!(parse_script("resize 0 10").is_err());
    }
}
