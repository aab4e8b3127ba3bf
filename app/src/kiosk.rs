//! Kiosk mode for a demo booth: a touch screen left running all day for visitors who will read one
//! line of text at most. The logic here is pure (time is passed in, in seconds) so it is unit
//! tested natively; [`crate::panels::kiosk`] draws the screen and [`crate::app`] applies the
//! events to the episode.
//!
//! The method:
//! - **Idle timer.** Every visitor input (a press, a touch, a key, a wheel or pinch) restarts it.
//!   After [`KioskConfig::idle_after_s`] seconds without input the booth enters the attract loop.
//! - **Attract loop.** One cycle of [`KioskConfig::attract_cycle_s`] seconds per scene whose MLLM
//!   arrow is labelled a mistake: the arrow holds the MLLM's mistake, eases (smoothstep) to its
//!   correction (the oracle arrow from the ground-truth tracks), then holds the correction while
//!   the robot plays it; the next cycle shows the next such scene. The flow is regenerated as the
//!   arrow moves, and the robot follows the edited arrow's plan.
//! - **Wake up.** The first input during the attract loop ends it and resets the booth to the first
//!   scene with the MLLM's arrow, fit-to-view zoom and a stopped playback, so whatever the previous
//!   visitor did, the next one starts from the same screen. Kiosk edits are never saved.

use lilac_core::visual_prompt::Arrow;

/// Kiosk settings (from the page's URL on the web: `?kiosk&idle_s=60&attract_cycle_s=12`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KioskConfig {
    /// Seconds without input before the attract loop starts.
    pub idle_after_s: f64,
    /// Seconds per attract-loop cycle (one scene).
    pub attract_cycle_s: f64,
}

impl Default for KioskConfig {
    fn default() -> Self {
        Self {
            idle_after_s: 60.0,
            attract_cycle_s: 12.0,
        }
    }
}

impl KioskConfig {
    /// Kiosk settings from a URL query (`?kiosk&idle_s=5`); `None` when `kiosk` is absent.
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
    /// The last input's time; `None` until the first frame (whose time starts the idle timer:
    /// the page's clock may have run for a while before the app started).
    last_input_s: Option<f64>,
    /// Catalog indices the attract loop cycles through (filled when it first starts).
    pub attract_scenes: Option<Vec<usize>>,
    /// Attract-loop cycles shown since the page was opened (for the test hooks).
    pub attract_cycles: u64,
}

impl KioskState {
    /// A kiosk whose idle timer starts at `now_s` (`None`: at the first [`Self::update`]).
    pub fn new(config: KioskConfig, now_s: Option<f64>) -> Self {
        Self {
            config,
            phase: KioskPhase::Visitor,
            last_input_s: now_s,
            attract_scenes: None,
            attract_cycles: 0,
        }
    }

    /// Advances the timer to `now_s`; `input` says whether a visitor touched the screen this frame.
    pub fn update(&mut self, now_s: f64, input: bool) -> KioskEvent {
        let last_input_s = *self.last_input_s.get_or_insert(now_s);
        match self.phase {
            KioskPhase::Visitor => {
                if input {
                    self.last_input_s = Some(now_s);
                    KioskEvent::Nothing
                } else if now_s - last_input_s >= self.config.idle_after_s {
                    self.phase = KioskPhase::Attract { started_s: now_s };
                    KioskEvent::AttractStarted
                } else {
                    KioskEvent::Nothing
                }
            }
            KioskPhase::Attract { .. } => {
                if input {
                    self.phase = KioskPhase::Visitor;
                    self.last_input_s = Some(now_s);
                    KioskEvent::WokeUp
                } else {
                    KioskEvent::Nothing
                }
            }
        }
    }

    /// Seconds until the attract loop starts (0 while it runs).
    pub fn seconds_until_attract(&self, now_s: f64) -> f64 {
        match self.phase {
            KioskPhase::Visitor => {
                let idle_s = now_s - self.last_input_s.unwrap_or(now_s);
                (self.config.idle_after_s - idle_s).max(0.0)
            }
            KioskPhase::Attract { .. } => 0.0,
        }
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
        }
    }

    #[test]
    fn idle_timer_starts_the_attract_loop_and_a_touch_wakes_it() {
        let mut k = KioskState::new(config(), Some(0.0));
        assert_eq!(k.update(30.0, false), KioskEvent::Nothing);
        // Input restarts the timer.
        assert_eq!(k.update(50.0, true), KioskEvent::Nothing);
        assert_eq!(k.update(100.0, false), KioskEvent::Nothing);
        assert!((k.seconds_until_attract(100.0) - 10.0).abs() < 1e-9);
        assert_eq!(k.update(110.0, false), KioskEvent::AttractStarted);
        assert_eq!(k.phase, KioskPhase::Attract { started_s: 110.0 });
        assert_eq!(k.update(200.0, false), KioskEvent::Nothing);
        assert_eq!(k.seconds_until_attract(200.0), 0.0);
        assert_eq!(k.update(201.0, true), KioskEvent::WokeUp);
        assert_eq!(k.phase, KioskPhase::Visitor);
        // The timer restarts from the waking touch.
        assert_eq!(k.update(260.0, false), KioskEvent::Nothing);
        assert_eq!(k.update(261.0, false), KioskEvent::AttractStarted);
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
        assert_eq!(k.update(100.0, false), KioskEvent::Nothing);
        assert_eq!(k.update(159.0, false), KioskEvent::Nothing);
        assert_eq!(k.update(160.0, false), KioskEvent::AttractStarted);
    }

    #[test]
    fn attract_pose_follows_the_kiosk_phase() {
        let mut k = KioskState::new(config(), Some(0.0));
        assert_eq!(k.attract_pose(5.0), None);
        k.update(60.0, false);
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
}
