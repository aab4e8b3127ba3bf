//! Kiosk mode for a demo booth: a touch screen left running all day for visitors who will read one
//! line of text at most. The logic here is pure (time is passed in, in seconds) so it is unit
//! tested natively; [`crate::panels::kiosk`] draws the screen and [`crate::app`] applies the
//! events to the episode.
//!
//! The method:
//! - **Idle timer, in wall time.** Every visitor input (a press, a touch, a key, a wheel or pinch)
//!   restarts it, and so does every frame while a finger or button is held down (a visitor resting
//!   a finger on the screen sends no events but is not gone), up to
//!   [`KioskConfig::max_hold_s`] after the last event, so a touch that never ends (a lost
//!   `touchend`, a sleeve on the glass) cannot keep the booth from its attract loop. After
//!   [`KioskConfig::idle_after_s`] seconds without input the booth enters the attract loop.
//!   Only the times of the frames that carry input count, never how many frames passed: at a low
//!   frame rate (a loaded machine, a software renderer) the browser delivers a touch's events
//!   across several frames, late, and the booth still starts its attract loop `idle_after_s`
//!   after the last of them, at the first frame after that (the app asks for that frame with
//!   `request_repaint_after`).
//! - **Attract loop.** One cycle of [`KioskConfig::attract_cycle_s`] seconds per scene whose MLLM
//!   arrow is labelled a mistake: the arrow holds the MLLM's mistake, eases (smoothstep) to its
//!   correction (the oracle arrow from the ground-truth tracks), then holds the correction while
//!   the robot plays it; the next cycle shows the next such scene. The flow is regenerated as the
//!   arrow moves, and the robot follows the edited arrow's plan.
//! - **Wake up.** The first input event during the attract loop (even one in the very frame the
//!   loop starts) ends it and resets the booth to the first scene with the MLLM's arrow,
//!   fit-to-view zoom and a stopped playback, so whatever the previous visitor did, the next one
//!   starts from the same screen. The rest of that touch (its moves and its end, in later frames)
//!   is the new visitor's input. Kiosk edits are never saved.

use lilac_core::visual_prompt::Arrow;

/// Kiosk settings (from the page's URL on the web: `?kiosk&idle_s=60&attract_cycle_s=12`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KioskConfig {
    /// Seconds without input before the attract loop starts.
    pub idle_after_s: f64,
    /// Seconds per attract-loop cycle (one scene).
    pub attract_cycle_s: f64,
    /// Seconds after the last input event during which a held finger or button still counts as a
    /// visitor (a touch that never ends stops counting then).
    pub max_hold_s: f64,
}

impl Default for KioskConfig {
    fn default() -> Self {
        Self {
            idle_after_s: 60.0,
            attract_cycle_s: 12.0,
            max_hold_s: 120.0,
        }
    }
}

impl KioskConfig {
    /// Kiosk settings from a URL query (`?kiosk&idle_s=5&attract_cycle_s=10&max_hold_s=120`); `None`
    /// when `kiosk` is absent.
    /// Values that are not positive finite numbers keep their defaults.
    pub fn from_query(query: &UrlQuery) -> Option<Self> {
        if !query.has("kiosk") {
            return None;
        }
        let mut c = Self::default();
        let positive = |k: &str| {
            query
                .get(k)
                .and_then(|v| v.parse::<f64>().ok())
                .filter(|v| v.is_finite() && *v > 0.0)
        };
        if let Some(v) = positive("idle_s") {
            c.idle_after_s = v;
        }
        if let Some(v) = positive("attract_cycle_s") {
            c.attract_cycle_s = v;
        }
        if let Some(v) = positive("max_hold_s") {
            c.max_hold_s = v;
        }
        Some(c)
    }
}

/// The `key=value&flag` pairs of a URL's query string (without percent-decoding: the app's keys
/// and values are plain words and numbers).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UrlQuery {
    pairs: Vec<(String, Option<String>)>,
}

impl UrlQuery {
    /// Parses `?a=1&b` or `a=1&b`.
    pub fn parse(query: &str) -> Self {
        let q = query.strip_prefix('?').unwrap_or(query);
        let pairs = q
            .split('&')
            .filter(|p| !p.is_empty())
            .map(|p| match p.split_once('=') {
                Some((k, v)) => (k.to_string(), Some(v.to_string())),
                None => (p.to_string(), None),
            })
            .collect();
        Self { pairs }
    }

    /// True when `key` appears, with or without a value.
    pub fn has(&self, key: &str) -> bool {
        self.pairs.iter().any(|(k, _)| k == key)
    }

    /// The first value of `key`.
    pub fn get(&self, key: &str) -> Option<&str> {
        self.pairs
            .iter()
            .find(|(k, _)| k == key)
            .and_then(|(_, v)| v.as_deref())
    }
}

/// Whom the booth is showing to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum KioskPhase {
    /// A visitor is (or was recently) using the screen.
    Visitor,
    /// Nobody touched the screen for a while: the attract loop runs since `started_s`.
    Attract { started_s: f64 },
}

/// A frame's visitor input, as [`KioskState::update`] reads it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct KioskInput {
    /// The frame's events contain a visitor's input ([`is_visitor_input`]).
    pub event: bool,
    /// A finger or mouse button is down (held since an earlier event).
    pub held: bool,
}

impl KioskInput {
    /// No input this frame.
    pub const NONE: Self = Self {
        event: false,
        held: false,
    };
    /// An input event this frame (a press, a touch's start, move or end, ...).
    pub const EVENT: Self = Self {
        event: true,
        held: false,
    };
    /// No event, but a finger or button still down.
    pub const HELD: Self = Self {
        event: false,
        held: true,
    };

    /// This frame's input from egui's input state.
    pub fn from_egui(i: &egui::InputState) -> Self {
        Self {
            event: is_visitor_input(&i.events),
            held: i.pointer.any_down() || i.any_touches(),
        }
    }
}

/// What [`KioskState::update`] asks the app to do this frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KioskEvent {
    Nothing,
    /// The idle time ran out: start the attract loop.
    AttractStarted,
    /// A visitor touched the screen during the attract loop: reset to the first scene.
    WokeUp,
}

/// The kiosk's idle timer and phase.
#[derive(Clone, Debug, PartialEq)]
pub struct KioskState {
    pub config: KioskConfig,
    pub phase: KioskPhase,
    /// When the idle timer last restarted (an input event, or a frame with a finger held); `None`
    /// until the first frame (whose time starts the idle timer: the page's clock may have run for
    /// a while before the app started).
    last_active_s: Option<f64>,
    /// The last input event's time (a held finger counts only [`KioskConfig::max_hold_s`] after it).
    last_event_s: Option<f64>,
    /// Catalog indices the attract loop cycles through (filled when it first starts).
    pub attract_scenes: Option<Vec<usize>>,
    /// Attract-loop cycles of the attract loops that ended (woken up), for the test hooks.
    cycles_of_ended_loops: u64,
    /// How many times a visitor woke the booth from its attract loop (for the test hooks).
    pub wake_ups: u64,
    /// When the attract loop last asked for a flow regeneration (see [`ATTRACT_FLOW_PERIOD_S`]).
    pub attract_flow_requested_s: Option<f64>,
    /// The arrow of that regeneration.
    pub attract_flow_arrow: Option<Arrow>,
}

/// While the attract loop moves the arrow, the flow is regenerated at most this often (seconds of
/// wall time); the keyframes (mistake, correction) are always regenerated.
pub const ATTRACT_FLOW_PERIOD_S: f64 = 0.2;

impl KioskState {
    /// A kiosk whose idle timer starts at `now_s` (`None`: at the first [`Self::update`]).
    pub fn new(config: KioskConfig, now_s: Option<f64>) -> Self {
        Self {
            config,
            phase: KioskPhase::Visitor,
            last_active_s: now_s,
            last_event_s: now_s,
            attract_scenes: None,
            cycles_of_ended_loops: 0,
            wake_ups: 0,
            attract_flow_requested_s: None,
            attract_flow_arrow: None,
        }
    }

    /// Advances the timer to `now_s` (the frame's wall time, in seconds) with the frame's `input`.
    pub fn update(&mut self, now_s: f64, input: KioskInput) -> KioskEvent {
        let last_active_s = *self.last_active_s.get_or_insert(now_s);
        let last_event_s = *self.last_event_s.get_or_insert(now_s);
        if input.event {
            self.last_event_s = Some(now_s);
        }
        match self.phase {
            KioskPhase::Visitor => {
                // A finger held down without events keeps the booth awake until max_hold_s
                // after the last event (in wall time, whenever the frames come).
                let active_s = if input.event {
                    now_s
                } else if input.held {
                    last_active_s.max(now_s.min(last_event_s + self.config.max_hold_s))
                } else {
                    last_active_s
                };
                self.last_active_s = Some(active_s);
                if now_s - active_s >= self.config.idle_after_s {
                    self.phase = KioskPhase::Attract { started_s: now_s };
                    // The visitor's edits replaced the arrow and its flow since the last loop.
                    self.attract_flow_requested_s = None;
                    self.attract_flow_arrow = None;
                    KioskEvent::AttractStarted
                } else {
                    KioskEvent::Nothing
                }
            }
            // Only an event wakes the booth: a finger still down from before cannot have been
            // held through the idle time unless its touch never ended.
            KioskPhase::Attract { started_s } => {
                if input.event {
                    self.cycles_of_ended_loops +=
                        attract_pose(now_s - started_s, self.config.attract_cycle_s).cycle + 1;
                    self.wake_ups += 1;
                    self.phase = KioskPhase::Visitor;
                    self.last_active_s = Some(now_s);
                    KioskEvent::WokeUp
                } else {
                    KioskEvent::Nothing
                }
            }
        }
    }

    /// Seconds until the attract loop starts if no input comes (0 while it runs). With a finger
    /// held, the time it would start once the hold stops counting.
    pub fn seconds_until_attract(&self, now_s: f64, held: bool) -> f64 {
        match self.phase {
            KioskPhase::Visitor => {
                let mut active_s = self.last_active_s.unwrap_or(now_s);
                if held {
                    let hold_until_s = self.last_event_s.unwrap_or(now_s) + self.config.max_hold_s;
                    active_s = active_s.max(now_s.min(hold_until_s));
                }
                (self.config.idle_after_s - (now_s - active_s)).max(0.0)
            }
            KioskPhase::Attract { .. } => 0.0,
        }
    }

    /// Attract-loop cycles shown since the page was opened, at `now_s` (each cycle begun counts,
    /// across all attract loops).
    pub fn attract_cycles(&self, now_s: f64) -> u64 {
        self.cycles_of_ended_loops + self.attract_pose(now_s).map_or(0, |p| p.cycle + 1)
    }

    /// Where the attract loop is at `now_s`, while it runs.
    pub fn attract_pose(&self, now_s: f64) -> Option<AttractPose> {
        match self.phase {
            KioskPhase::Attract { started_s } => {
                Some(attract_pose(now_s - started_s, self.config.attract_cycle_s))
            }
            KioskPhase::Visitor => None,
        }
    }
}

/// A moment of the attract loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AttractPose {
    /// Which cycle (0, 1, ...): selects the scene.
    pub cycle: u64,
    /// 0 = the MLLM's mistake, 1 = the correction.
    pub mix: f64,
    /// The correction is reached and held (the robot plays it).
    pub holding_correction: bool,
}

/// Fractions of a cycle: hold the mistake until [`MOVE_START`], ease to the correction until
/// [`MOVE_END`], hold the correction for the rest.
pub const MOVE_START: f64 = 0.25;
pub const MOVE_END: f64 = 0.5;

/// The attract loop's keyframes at `t_s` seconds after it started, with cycles of `cycle_s`.
pub fn attract_pose(t_s: f64, cycle_s: f64) -> AttractPose {
    let cycle_s = if cycle_s.is_finite() && cycle_s > 0.0 {
        cycle_s
    } else {
        KioskConfig::default().attract_cycle_s
    };
    let t = t_s.max(0.0);
    let cycle = (t / cycle_s).floor();
    let f = t / cycle_s - cycle;
    let mix = if f < MOVE_START {
        0.0
    } else if f < MOVE_END {
        smoothstep((f - MOVE_START) / (MOVE_END - MOVE_START))
    } else {
        1.0
    };
    AttractPose {
        cycle: cycle as u64,
        mix,
        holding_correction: f >= MOVE_END,
    }
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// The arrow between `from` (mix 0) and `to` (mix 1), both ends linearly.
pub fn lerp_arrow(from: Arrow, to: Arrow, mix: f64) -> Arrow {
    // The ends exactly (a + (b - a) is not always b in floating point).
    if mix <= 0.0 {
        return from;
    }
    if mix >= 1.0 {
        return to;
    }
    let l = |a: [f64; 2], b: [f64; 2]| [a[0] + (b[0] - a[0]) * mix, a[1] + (b[1] - a[1]) * mix];
    Arrow::new(l(from.start, to.start), l(from.end, to.end))
}

/// The scene (catalog index) of attract cycle `cycle`: the scenes in `scenes` in turn, or the
/// first scene when there is none.
pub fn attract_scene(cycle: u64, scenes: &[usize]) -> usize {
    if scenes.is_empty() {
        return 0;
    }
    scenes[(cycle % scenes.len() as u64) as usize]
}

/// True when this frame's events contain a visitor's input (a press, a touch, a key, a wheel or
/// pinch); pointer movement alone (a mouse bumped) does not count.
pub fn is_visitor_input(events: &[egui::Event]) -> bool {
    events.iter().any(|e| match e {
        egui::Event::PointerButton { pressed, .. } => *pressed,
        egui::Event::Touch { .. } | egui::Event::MouseWheel { .. } | egui::Event::Zoom(_) => true,
        egui::Event::Key { pressed, .. } => *pressed,
        _ => false,
    })
}

/// The one line of text the kiosk shows, telling a stranger what to do.
pub fn instruction_line(phase: KioskPhase, has_arrow: bool) -> &'static str {
    match phase {
        KioskPhase::Attract { .. } => {
            "The AI drew the thin orange arrow wrong; the red one fixes it. Touch the screen to try!"
        }
        KioskPhase::Visitor if has_arrow => {
            "Drag the big red dot to show the robot where to go: its predicted motion follows your arrow."
        }
        KioskPhase::Visitor => "Draw an arrow on the picture with your finger to show the robot what to move.",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> KioskConfig {
        KioskConfig {
            idle_after_s: 60.0,
            attract_cycle_s: 10.0,
            max_hold_s: 120.0,
        }
    }

    #[test]
    fn idle_timer_starts_the_attract_loop_and_a_touch_wakes_it() {
        let mut k = KioskState::new(config(), Some(0.0));
        assert_eq!(k.update(30.0, KioskInput::NONE), KioskEvent::Nothing);
        // Input restarts the timer.
        assert_eq!(k.update(50.0, KioskInput::EVENT), KioskEvent::Nothing);
        assert_eq!(k.update(100.0, KioskInput::NONE), KioskEvent::Nothing);
        assert!((k.seconds_until_attract(100.0, false) - 10.0).abs() < 1e-9);
        assert_eq!(
            k.update(110.0, KioskInput::NONE),
            KioskEvent::AttractStarted
        );
        assert_eq!(k.phase, KioskPhase::Attract { started_s: 110.0 });
        assert_eq!(k.update(200.0, KioskInput::NONE), KioskEvent::Nothing);
        assert_eq!(k.seconds_until_attract(200.0, false), 0.0);
        assert_eq!(k.update(201.0, KioskInput::EVENT), KioskEvent::WokeUp);
        assert_eq!(k.phase, KioskPhase::Visitor);
        // The timer restarts from the waking touch.
        assert_eq!(k.update(260.0, KioskInput::NONE), KioskEvent::Nothing);
        assert_eq!(
            k.update(261.0, KioskInput::NONE),
            KioskEvent::AttractStarted
        );
    }

    #[test]
    fn attract_keyframes_hold_the_mistake_move_then_hold_the_correction() {
        let p = |t| attract_pose(t, 10.0);
        assert_eq!(p(0.0).mix, 0.0);
        assert_eq!(p(2.4).mix, 0.0);
        assert!(!p(2.4).holding_correction);
        // Halfway through the move (smoothstep is symmetric).
        assert!((p(3.75).mix - 0.5).abs() < 1e-9);
        assert!(p(3.0).mix > 0.0 && p(3.0).mix < p(4.0).mix && p(4.0).mix < 1.0);
        assert_eq!(p(5.0).mix, 1.0);
        assert!(p(9.99).holding_correction);
        // The next cycle starts from the next scene's mistake.
        assert_eq!(p(10.0).cycle, 1);
        assert_eq!(p(10.0).mix, 0.0);
        assert_eq!(p(-1.0).cycle, 0);
        // A bad cycle length falls back to the default instead of dividing by zero.
        assert_eq!(attract_pose(5.0, 0.0).cycle, 0);
    }

    #[test]
    fn without_a_start_time_the_first_frame_starts_the_idle_timer() {
        let mut k = KioskState::new(config(), None);
        // The page's clock ran for 100 s before the app's first frame.
        assert_eq!(k.update(100.0, KioskInput::NONE), KioskEvent::Nothing);
        assert_eq!(k.update(159.0, KioskInput::NONE), KioskEvent::Nothing);
        assert_eq!(
            k.update(160.0, KioskInput::NONE),
            KioskEvent::AttractStarted
        );
    }

    #[test]
    fn attract_pose_follows_the_kiosk_phase() {
        let mut k = KioskState::new(config(), Some(0.0));
        assert_eq!(k.attract_pose(5.0), None);
        k.update(60.0, KioskInput::NONE);
        assert_eq!(k.attract_pose(75.0).map(|p| p.cycle), Some(1));
    }

    #[test]
    fn arrows_interpolate_and_scenes_cycle() {
        let a = Arrow::new([0.0, 0.0], [10.0, 0.0]);
        let b = Arrow::new([10.0, 10.0], [0.0, 20.0]);
        assert_eq!(lerp_arrow(a, b, 0.0), a);
        assert_eq!(lerp_arrow(a, b, 1.0), b);
        assert_eq!(lerp_arrow(a, b, 0.5), Arrow::new([5.0, 5.0], [5.0, 10.0]));
        assert_eq!(attract_scene(0, &[3, 5]), 3);
        assert_eq!(attract_scene(3, &[3, 5]), 5);
        assert_eq!(attract_scene(7, &[]), 0);
    }

    #[test]
    fn url_query_enables_the_kiosk_with_its_timings() {
        let q = UrlQuery::parse("?kiosk&idle_s=5&attract_cycle_s=10&renderer=webgl");
        assert_eq!(q.get("renderer"), Some("webgl"));
        assert!(q.has("kiosk"));
        assert_eq!(q.get("kiosk"), None);
        let c = KioskConfig::from_query(&q).unwrap();
        assert_eq!((c.idle_after_s, c.attract_cycle_s), (5.0, 10.0));
        let held = KioskConfig::from_query(&UrlQuery::parse("kiosk&max_hold_s=30")).unwrap();
        assert_eq!(held.max_hold_s, 30.0);
        assert_eq!(
            KioskConfig::from_query(&UrlQuery::parse("renderer=webgl")),
            None
        );
        let bad = KioskConfig::from_query(&UrlQuery::parse("kiosk&idle_s=-3&attract_cycle_s=x"));
        assert_eq!(bad, Some(KioskConfig::default()));
        assert_eq!(UrlQuery::parse(""), UrlQuery::default());
    }

    #[test]
    fn only_presses_and_touches_count_as_input() {
        let moved = egui::Event::PointerMoved(egui::pos2(1.0, 1.0));
        assert!(!is_visitor_input(std::slice::from_ref(&moved)));
        let press = egui::Event::PointerButton {
            pos: egui::pos2(1.0, 1.0),
            button: egui::PointerButton::Primary,
            pressed: true,
            modifiers: Default::default(),
        };
        assert!(is_visitor_input(&[moved, press]));
        assert!(is_visitor_input(&[egui::Event::Zoom(1.1)]));
    }

    // Low frame rates: the booth's machine may draw a frame every few seconds (a software renderer
    // under load), and the browser then delivers a touch's events late and spread over frames.

    fn booth(idle_after_s: f64, max_hold_s: f64) -> KioskState {
        KioskState::new(
            KioskConfig {
                idle_after_s,
                attract_cycle_s: 10.0,
                max_hold_s,
            },
            Some(0.0),
        )
    }

    /// Runs frames at the given times with the given input; returns the times of the events.
    fn frames(k: &mut KioskState, frames: &[(f64, KioskInput)]) -> Vec<(f64, KioskEvent)> {
        frames
            .iter()
            .map(|&(t, input)| (t, k.update(t, input)))
            .filter(|(_, e)| *e != KioskEvent::Nothing)
            .collect()
    }

    /// Frames every `dt_s` from `from_s` (inclusive) to `to_s` (exclusive), all with `input`.
    fn every(from_s: f64, to_s: f64, dt_s: f64, input: KioskInput) -> Vec<(f64, KioskInput)> {
        let n = ((to_s - from_s) / dt_s).ceil() as usize;
        (0..n).map(|i| (from_s + i as f64 * dt_s, input)).collect()
    }

    #[test]
    fn frames_two_seconds_apart_start_the_attract_loop_at_the_first_frame_past_the_idle_time() {
        let mut k = booth(10.0, 120.0);
        // A tap lands in the frame at 4 s; then frames every 2 s without input.
        let mut f = vec![(0.0, KioskInput::NONE), (2.0, KioskInput::NONE)];
        f.push((4.0, KioskInput::EVENT));
        f.extend(every(6.0, 30.0, 2.0, KioskInput::NONE));
        assert_eq!(frames(&mut k, &f), vec![(14.0, KioskEvent::AttractStarted)]);
        // Frames 3.5 s apart: 4 + 10 = 14 is not a frame time; the first frame after it is 14.5.
        let mut k = booth(10.0, 120.0);
        let mut f = vec![(4.0, KioskInput::EVENT)];
        f.extend(every(7.5, 30.0, 3.5, KioskInput::NONE));
        assert_eq!(frames(&mut k, &f), vec![(14.5, KioskEvent::AttractStarted)]);
        // The repaint the app asks for comes when the loop is due, whatever the frame rate.
        let mut k = booth(10.0, 120.0);
        k.update(4.0, KioskInput::EVENT);
        assert!((k.seconds_until_attract(7.5, false) - 6.5).abs() < 1e-9);
        assert_eq!(k.seconds_until_attract(14.5, false), 0.0);
    }

    #[test]
    fn a_touch_whose_start_and_end_land_in_different_frames_keeps_the_booth_awake_while_held() {
        let mut k = booth(10.0, 120.0);
        // Touch start at 2 s, the finger rests (no events, frames every 2 s) until it lifts in
        // the frame at 40 s: far longer than the idle time, yet the visitor is still there.
        let mut f = vec![(
            2.0,
            KioskInput {
                event: true,
                held: true,
            },
        )];
        f.extend(every(4.0, 40.0, 2.0, KioskInput::HELD));
        f.push((40.0, KioskInput::EVENT));
        f.extend(every(42.0, 70.0, 2.0, KioskInput::NONE));
        assert_eq!(frames(&mut k, &f), vec![(50.0, KioskEvent::AttractStarted)]);
        // While held, the app is told the loop is a whole idle time away.
        let mut k = booth(10.0, 120.0);
        k.update(
            2.0,
            KioskInput {
                event: true,
                held: true,
            },
        );
        k.update(30.0, KioskInput::HELD);
        assert_eq!(k.seconds_until_attract(31.0, true), 10.0);
    }

    #[test]
    fn a_touch_that_never_ends_cannot_keep_the_booth_from_its_attract_loop() {
        let mut k = booth(10.0, 30.0);
        // The touch end is lost: egui reports the finger down forever, with no more events.
        let mut f = vec![(
            0.0,
            KioskInput {
                event: true,
                held: true,
            },
        )];
        f.extend(every(2.0, 200.0, 2.0, KioskInput::HELD));
        // It counts until 30 s after its last event; the idle time runs from there.
        assert_eq!(frames(&mut k, &f), vec![(40.0, KioskEvent::AttractStarted)]);
        // The stuck finger does not wake the loop; the next visitor's tap does.
        assert_eq!(k.update(202.0, KioskInput::HELD), KioskEvent::Nothing);
        assert_eq!(
            k.update(
                204.0,
                KioskInput {
                    event: true,
                    held: true
                }
            ),
            KioskEvent::WokeUp
        );
        // seconds_until_attract with the stuck finger: the hold counts until 234 s.
        assert!((k.seconds_until_attract(230.0, true) - 10.0).abs() < 1e-9);
        assert!((k.seconds_until_attract(240.0, true) - 4.0).abs() < 1e-9);
    }

    #[test]
    fn a_tap_in_the_frame_the_attract_loop_would_start_keeps_the_visitor() {
        let mut k = booth(10.0, 120.0);
        let mut f = every(0.0, 10.0, 2.0, KioskInput::NONE);
        // The frame at 10 s is when the loop is due, and it carries a tap: the visitor wins.
        f.push((10.0, KioskInput::EVENT));
        f.extend(every(12.0, 30.0, 2.0, KioskInput::NONE));
        assert_eq!(frames(&mut k, &f), vec![(20.0, KioskEvent::AttractStarted)]);
        assert_eq!(k.wake_ups, 0);
    }

    #[test]
    fn a_tap_in_the_first_frame_of_the_attract_loop_wakes_it_once_though_its_end_comes_later() {
        let mut k = booth(10.0, 120.0);
        assert_eq!(k.update(10.0, KioskInput::NONE), KioskEvent::AttractStarted);
        // The very next frame (2 s later) carries the touch start; its end lands two frames on.
        assert_eq!(
            k.update(
                12.0,
                KioskInput {
                    event: true,
                    held: true
                }
            ),
            KioskEvent::WokeUp
        );
        assert_eq!(k.update(14.0, KioskInput::HELD), KioskEvent::Nothing);
        assert_eq!(k.update(16.0, KioskInput::EVENT), KioskEvent::Nothing);
        assert_eq!(k.phase, KioskPhase::Visitor);
        assert_eq!(k.wake_ups, 1);
        // The idle time runs from the touch's end.
        assert_eq!(k.update(25.9, KioskInput::NONE), KioskEvent::Nothing);
        assert_eq!(k.update(26.0, KioskInput::NONE), KioskEvent::AttractStarted);
        // A tap arriving in the same frame as the loop starts (frame time == due time, with the
        // tap) was covered above; a tap in the frame at which the loop started is this one:
        assert_eq!(k.update(26.0, KioskInput::EVENT), KioskEvent::WokeUp);
        assert_eq!(k.wake_ups, 2);
    }

    #[test]
    fn attract_cycles_count_over_all_attract_loops() {
        let mut k = booth(60.0, 120.0);
        assert_eq!(k.attract_cycles(30.0), 0);
        k.update(60.0, KioskInput::NONE);
        // Cycles of 10 s: at 85 s the third cycle is shown.
        assert_eq!(k.attract_cycles(85.0), 3);
        k.update(85.0, KioskInput::EVENT);
        assert_eq!(k.attract_cycles(100.0), 3);
        k.update(145.0, KioskInput::NONE);
        // The second loop's first cycle adds to the first loop's three.
        assert_eq!(k.attract_cycles(150.0), 4);
        assert_eq!(k.attract_cycles(171.0), 6);
    }

    #[test]
    fn whatever_a_visitor_does_the_booth_returns_to_its_attract_loop() {
        // Random visits (seeded): frames 0.05-3 s apart, taps, drags, holds that end and holds
        // that never end; after each, nobody touches the screen and frames come every 0-3 s. The
        // loop must start at the first frame at or after idle_after_s past the last input (or
        // past max_hold_s + idle_after_s after the last event of a touch that never ends).
        let mut seed: u64 = 0x5eed14;
        let mut rand = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let (idle_s, hold_s) = (10.0, 30.0);
        for visit in 0..200 {
            let mut k = booth(idle_s, hold_s);
            let mut t = 0.0;
            k.update(t, KioskInput::NONE);
            let (mut last_event_s, mut held) = (0.0, false);
            for _ in 0..(1 + (rand() * 30.0) as usize) {
                t += 0.05 + rand() * 2.95;
                let r = rand();
                let input = if r < 0.3 {
                    // A tap, its start and end in one frame.
                    held = false;
                    KioskInput::EVENT
                } else if r < 0.5 {
                    held = true;
                    KioskInput { event: true, held }
                } else if r < 0.7 && held {
                    KioskInput::HELD
                } else if r < 0.8 && held {
                    held = false;
                    KioskInput::EVENT
                } else {
                    KioskInput { event: false, held }
                };
                if input.event {
                    last_event_s = t;
                }
                k.update(t, input);
            }
            // The visitor leaves (the touch stays stuck if `held`). An event restarts the idle
            // time; after the last one only a stuck touch counts, for at most hold_s.
            let stuck = held;
            let earliest_s = last_event_s + idle_s;
            let latest_s = last_event_s + if stuck { hold_s } else { 0.0 } + idle_s + 3.0;
            if let KioskPhase::Attract { started_s } = k.phase {
                // A pause or a long hold already let the loop start during the visit.
                assert!(
                    started_s >= earliest_s,
                    "visit {visit}: loop at {started_s:.2} s"
                );
                continue;
            }
            let mut started = None;
            while started.is_none() && t < latest_s + 10.0 {
                t += rand() * 3.0;
                if k.update(
                    t,
                    KioskInput {
                        event: false,
                        held: stuck,
                    },
                ) == KioskEvent::AttractStarted
                {
                    started = Some(t);
                }
            }
            let Some(s) = started else {
                panic!("visit {visit}: no attract loop by t = {t:.1} s");
            };
            assert!(
                (earliest_s - 1e-9..latest_s).contains(&s),
                "visit {visit}: attract loop at {s:.2} s, expected in [{earliest_s:.2}, {latest_s:.2})"
            );
            if !stuck {
                // At most one frame (< 3 s) after the idle time ran out.
                assert!(
                    s < earliest_s + 3.0,
                    "visit {visit}: attract loop at {s:.2} s"
                );
            }
        }
    }
}
