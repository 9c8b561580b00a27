//! What the viewer's keys, mouse and scripts do, independent of any window: [`Action`]s, the key
//! map, the help text, and the `--script` format (one step per line), so the bookkeeping is tested
//! without a display.
//!
//! Script lines (blank lines and `#` comments ignored):
//! `key K` (K as on the keyboard: `1`–`6`, `[`, `]`, `,`, `.`, `e`, `i`, `l`, `p`, `u`, `b`, `s`, `r`,
//! `h`, `esc`), `drag DX DY` (pixels, as a mouse drag), `wheel N` (notches), `resize W H` (asks the
//! window system for that inner size and waits for it), `wait MS`, `touch PATH` (writes the
//! window's X11 id, or 0, to PATH once everything before it is on screen), `quit`; and what the
//! panel does: `set max-error E`, `set tolerance T`, `set time-step N`, `set integrator NAME`,
//! `tf-point I VALUE OPACITY` (moves control point I, kept between its neighbours), `tf-add VALUE
//! OPACITY`, `tf-colour I R G B`, `tf-delete I`, `tf-preset NAME`, `importance-point I VALUE
//! WEIGHT`, `clip X0 Y0 Z0 X1 Y1 Z1` (sample indices) or `clip off`, and `screenshot PATH` (the whole window, interface included, as PNG, once everything
//! before it is on screen).

use crate::optics::Integrator;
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
    /// Show or hide the side panel.
    TogglePanel,
    /// Show or hide the bounding box and orientation axes.
    ToggleAnnotations,
    SetMaxError(f32),
    SetTolerance(f32),
    SetTimeStep(usize),
    SetIntegrator(Integrator),
    /// Replace the transfer function's control points (data units), as the editor does.
    SetTransfer(Vec<[f32; 5]>),
    EditTransfer(TransferEdit),
    /// Replace the importance function's points (data units).
    SetImportance(Vec<[f32; 2]>),
    /// Move importance point `i` to `(value, weight)`.
    MoveImportance(usize, f32, f32),
    /// Clip to this box `[x0, y0, z0, x1, y1, z1]` (sample indices), or not at all.
    SetClip(Option<[f32; 6]>),
}

/// One edit of the transfer function's control points (see [`super::transfer_editor`]).
#[derive(Debug, Clone, PartialEq)]
pub enum TransferEdit {
    Move { index: usize, value: f32, opacity: f32 },
    Add { value: f32, opacity: f32 },
    Colour { index: usize, rgb: [f32; 3] },
    Delete(usize),
    Preset(String),
}

/// Script-only steps.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    Do(Action),
    Wait(u64),
    Touch(PathBuf),
    Resize(u32, u32),
    Screenshot(PathBuf),
    /// Probe frame pixel `(x, y)` and print what is there.
    Probe(u32, u32),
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
        "u" => Action::TogglePanel,
        "b" => Action::ToggleAnnotations,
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
         P: perspective/orthographic   U: side panel on/off   B: bounding box and axes on/off\n\
         S: save the framebuffer (PNG + EXR) and its scene (TOML)\n\
         R: render the zero-error CPU reference for this view and show RMS/max against it\n\
         H: this help   Esc: quit",
        methods.join("   "),
        MAX_ERRORS,
        TOLERANCES
    )
}

/// A `set NAME VALUE` script line's action.
fn setting(name: &str, value: &str) -> Option<Action> {
    let number = || value.parse::<f32>().ok().filter(|v| v.is_finite() && *v >= 0.0);
    Some(match name {
        "max-error" => Action::SetMaxError(number()?),
        "tolerance" => Action::SetTolerance(number()?),
        "time-step" => Action::SetTimeStep(value.parse().ok()?),
        "integrator" => Action::SetIntegrator(match value {
            "fast" => Integrator::Fast,
            "accurate" => Integrator::Accurate,
            "paper" => Integrator::Paper,
            _ => return None,
        }),
        _ => return None,
    })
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
            "screenshot" if words.len() == 2 => Step::Screenshot(PathBuf::from(words[1])),
            "probe" if words.len() == 3 => {
                let px = |i: usize| words[i].parse::<u32>().map_err(|_| bad());
                Step::Probe(px(1)?, px(2)?)
            }
            "set" if words.len() == 3 => Step::Do(setting(words[1], words[2]).ok_or_else(bad)?),
            "tf-point" if words.len() == 4 => {
                let index = words[1].parse().map_err(|_| bad())?;
                let (value, opacity) = (num(2).ok_or_else(bad)?, num(3).ok_or_else(bad)?);
                Step::Do(Action::EditTransfer(TransferEdit::Move { index, value, opacity }))
            }
            "tf-add" if words.len() == 3 => {
                let (value, opacity) = (num(1).ok_or_else(bad)?, num(2).ok_or_else(bad)?);
                Step::Do(Action::EditTransfer(TransferEdit::Add { value, opacity }))
            }
            "tf-colour" if words.len() == 5 => {
                let index = words[1].parse().map_err(|_| bad())?;
                let c = |i: usize| num(i).filter(|v| (0.0..=1.0).contains(v)).ok_or_else(bad);
                Step::Do(Action::EditTransfer(TransferEdit::Colour { index, rgb: [c(2)?, c(3)?, c(4)?] }))
            }
            "tf-delete" if words.len() == 2 => {
                Step::Do(Action::EditTransfer(TransferEdit::Delete(words[1].parse().map_err(|_| bad())?)))
            }
            "tf-preset" if words.len() == 2 && super::transfer_editor::PRESETS.contains(&words[1]) => {
                Step::Do(Action::EditTransfer(TransferEdit::Preset(words[1].to_string())))
            }
            "clip" if words.len() == 2 && words[1] == "off" => Step::Do(Action::SetClip(None)),
            "clip" if words.len() == 7 => {
                let c: Option<Vec<f32>> = (1..7).map(num).collect();
                let c: [f32; 6] = c.ok_or_else(bad)?.try_into().map_err(|_| bad())?;
                if (0..3).any(|a| c[a] >= c[a + 3]) {
                    return Err(bad());
                }
                Step::Do(Action::SetClip(Some(c)))
            }
            "importance-point" if words.len() == 4 => {
                let index = words[1].parse().map_err(|_| bad())?;
                Step::Do(Action::MoveImportance(index, num(2).ok_or_else(bad)?, num(3).ok_or_else(bad)?))
            }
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

    #[test]
    fn the_panel_s_script_lines_parse_and_bad_ones_are_named() {
        let s = parse_script(
            "set max-error 0.01\nset integrator accurate\nset time-step 3\ntf-point 2 120 0.4\ntf-add 50 0.1\n\
             tf-colour 1 1 0.5 0\ntf-delete 3\ntf-preset viridis\nimportance-point 0 10 2\nscreenshot /tmp/w.png\nkey u\n\
             clip 0 0 10 64 64 40\nclip off\nprobe 3 4\n",
        )
        .unwrap();
        let edit = |e| Step::Do(Action::EditTransfer(e));
        assert_eq!(
            s,
            vec![
                Step::Do(Action::SetMaxError(0.01)),
                Step::Do(Action::SetIntegrator(Integrator::Accurate)),
                Step::Do(Action::SetTimeStep(3)),
                edit(TransferEdit::Move { index: 2, value: 120.0, opacity: 0.4 }),
                edit(TransferEdit::Add { value: 50.0, opacity: 0.1 }),
                edit(TransferEdit::Colour { index: 1, rgb: [1.0, 0.5, 0.0] }),
                edit(TransferEdit::Delete(3)),
                edit(TransferEdit::Preset("viridis".into())),
                Step::Do(Action::MoveImportance(0, 10.0, 2.0)),
                Step::Screenshot(PathBuf::from("/tmp/w.png")),
                Step::Do(Action::TogglePanel),
                Step::Do(Action::SetClip(Some([0.0, 0.0, 10.0, 64.0, 64.0, 40.0]))),
                Step::Do(Action::SetClip(None)),
                Step::Probe(3, 4),
            ]
        );
        for bad in [
            "set max-error -1",
            "set integrator exact",
            "set zoom 2",
            "tf-colour 1 2 0 0",
            "tf-preset jet",
            "tf-point x 1 1",
        ] {
            assert_eq!(parse_script(bad).unwrap_err(), format!("script line 1: cannot read '{bad}'"));
        }
    }
}
