//! Runs flow prediction off the UI thread: a worker thread natively, small synchronous steps on the
//! web (where `std::thread` is unavailable). Newest job per slot wins, so dragging a handle never
//! queues up stale work.
//!
//! A job that panics (natively) is caught: its slot gets an error result naming the failure, the
//! worker records it ([`FlowWorker::last_failure`], shown in the flow panel) and goes on with the
//! next job; if the thread is gone anyway, the next submit starts a new one. So a bad input can
//! never leave the UI "busy" for ever.
//!
//! On the web the models load after the first frame ([`FlowWorker::new_deferred_until`], [`StagedLoad`]):
//! the browser compiles wasm functions lazily, on their first call, so everything that runs before
//! the first frame is paid twice there (compiled, then run). The checkpoints are decoded in a
//! frame at least 0.1 s after the first, before its predictions, and the page shows the scene
//! sooner.

use std::sync::Arc;

use lilac_core::camera::PinholeCamera;
use lilac_core::detok::refine::{default_refiner, RefineDecoder};
use lilac_core::flow::{FlowPredictor, FlowQuery, Tracks};
use lilac_core::pipeline::{
    default_hsr_start, trajectory_from_flow_timed, PipelineTimes, TrajectoryInput, TrajectoryOutput,
};
use lilac_core::scene::{DepthMap, RgbImage};
use lilac_core::visual_prompt::Arrow;

/// Which comparison a prediction belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum FlowSlot {
    /// No visual prompt.
    NoArrow,
    /// The MLLM's arrow as loaded.
    Mllm,
    /// The user's edited arrow.
    Edited,
}

impl FlowSlot {
    pub const ALL: [FlowSlot; 3] = [FlowSlot::NoArrow, FlowSlot::Mllm, FlowSlot::Edited];

    pub fn label(self) -> &'static str {
        match self {
            FlowSlot::NoArrow => "no arrow",
            FlowSlot::Mllm => "MLLM arrow",
            FlowSlot::Edited => "edited arrow",
        }
    }
}

/// A prediction request.
#[derive(Clone, Debug)]
pub struct FlowJob {
    /// Increases with every request, so results can be matched to the newest one.
    pub generation: u64,
    pub slot: FlowSlot,
    pub episode_id: String,
    pub rgb: Arc<RgbImage>,
    pub camera: PinholeCamera,
    pub instruction: String,
    pub arrow: Option<Arrow>,
    /// A person drew or changed the arrow (see `FlowQuery::arrow_trusted`).
    pub arrow_trusted: bool,
    pub query_points: Vec<[f64; 2]>,
    pub horizon: usize,
    /// Depth for lifting the flow to 3D and planning the robot (none: flow only).
    pub depth: Option<Arc<DepthMap>>,
    pub world_from_camera: Option<[[f64; 4]; 4]>,
    /// Triage the arrow first with these thresholds ([`lilac_core::triage`]; the MLLM slot with the
    /// flow panel's "triage the MLLM arrow" on): the flow is then predicted without the arrow, with
    /// it trusted, or as given, by its suspicion.
    pub triage: Option<lilac_core::triage::TriageConfig>,
    /// The MLLM's box of the target, which the triage's suspicion reads.
    pub mllm_bbox: Option<[f64; 4]>,
}

/// A finished prediction.
#[derive(Clone, Debug)]
pub struct FlowResult {
    pub generation: u64,
    pub slot: FlowSlot,
    pub episode_id: String,
    pub arrow: Option<Arrow>,
    pub tracks: Result<Tracks, String>,
    /// Flow → 3D → end-effector trajectory → HSR plan; `None` without depth.
    pub trajectory: Option<Result<Arc<TrajectoryOutput>, String>>,
    /// Flow inference time.
    pub duration_ms: f64,
    /// Trajectory and IK time.
    pub trajectory_ms: f64,
    /// The trajectory's stages (lift, trajectory, plan); zero without a trajectory.
    pub stage_times: PipelineTimes,
    /// What the triage did with the arrow, when the job asked for it.
    pub triage: Option<lilac_core::triage::TriageDecision>,
}

/// One job, start to end, on the calling thread: the flow, then (with depth) the trajectory and
/// the robot's plan. The worker runs this; the drag benchmark calls it directly.
pub fn run_job(
    predictor: &dyn FlowPredictor,
    refiner: Option<&RefineDecoder>,
    job: FlowJob,
) -> FlowResult {
    let start = web_time::Instant::now();
    let query = FlowQuery {
        rgb: &job.rgb,
        camera: &job.camera,
        instruction: &job.instruction,
        arrow: job.arrow,
        query_points: &job.query_points,
        horizon: job.horizon,
        arrow_trusted: job.arrow_trusted,
    };
    let (tracks, triage) = match &job.triage {
        Some(cfg) => {
            let ctx = lilac_core::triage::TriageContext {
                mllm_bbox: job.mllm_bbox,
                depth: job.depth.as_deref(),
                world_from_camera: job.world_from_camera.as_ref(),
            };
            match lilac_core::triage::triaged_flow(predictor, &query, &ctx, cfg) {
                Ok(t) => (Ok(t.flow), Some(t.decision)),
                Err(e) => (Err(e.to_string()), None),
            }
        }
        None => (predictor.predict(&query).map_err(|e| e.to_string()), None),
    };
    let duration_ms = start.elapsed().as_secs_f64() * 1e3;
    let start = web_time::Instant::now();
    let mut stage_times = PipelineTimes::default();
    let trajectory = match (&tracks, &job.depth) {
        (Ok(t), Some(depth)) => Some(
            trajectory_from_flow_timed(&TrajectoryInput {
                camera: &job.camera,
                depth: Some(depth),
                tracks: t,
                visibility: None,
                instruction: &job.instruction,
                world_from_camera: job.world_from_camera.as_ref(),
                start: default_hsr_start(),
                rgb: Some(job.rgb.as_ref()),
                refiner,
                detok: lilac_core::detok::DetokConfig::default(),
            })
            .map(|(out, times)| {
                stage_times = times;
                Arc::new(out)
            })
            .map_err(|e| e.to_string()),
        ),
        _ => None,
    };
    FlowResult {
        generation: job.generation,
        slot: job.slot,
        episode_id: job.episode_id,
        arrow: job.arrow,
        tracks,
        trajectory,
        duration_ms,
        trajectory_ms: start.elapsed().as_secs_f64() * 1e3,
        stage_times,
        triage,
    }
}

/// [`run_job`], with a panic turned into an error result for the job's slot (native only; on the
/// web a panic aborts, so inputs are validated before they reach the worker).
fn run_job_guarded(
    predictor: &dyn FlowPredictor,
    refiner: Option<&RefineDecoder>,
    job: FlowJob,
) -> FlowResult {
    #[cfg(not(target_arch = "wasm32"))]
    {
        let (generation, slot, episode_id, arrow) =
            (job.generation, job.slot, job.episode_id.clone(), job.arrow);
        let caught = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            run_job(predictor, refiner, job)
        }));
        caught.unwrap_or_else(|payload| {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            log::error!(
                "flow job for {episode_id} ({}) panicked: {what}",
                slot.label()
            );
            FlowResult {
                generation,
                slot,
                episode_id,
                arrow,
                tracks: Err(format!("{PANIC_PREFIX}{what}")),
                trajectory: None,
                duration_ms: 0.0,
                trajectory_ms: 0.0,
                stage_times: PipelineTimes::default(),
                triage: None,
            }
        })
    }
    #[cfg(target_arch = "wasm32")]
    run_job(predictor, refiner, job)
}

/// Start of the error of a job that panicked.
pub const PANIC_PREFIX: &str = "the flow worker failed on this input and was restarted: ";

/// Keeps only the newest job per slot.
fn newest_per_slot(jobs: Vec<FlowJob>) -> Vec<FlowJob> {
    let mut out: Vec<FlowJob> = Vec::new();
    for job in jobs {
        match out.iter_mut().find(|j| j.slot == job.slot) {
            Some(existing) if existing.generation < job.generation => *existing = job,
            Some(_) => {}
            None => out.push(job),
        }
    }
    out.sort_by_key(|j| j.slot);
    out
}

/// The bundled refinement decoder of the action de-tokenizer (coarse trajectories only if it fails).
/// The bundled trajectory refiner, `None` (logged) when it cannot be loaded.
pub fn load_refiner() -> Option<RefineDecoder> {
    match default_refiner() {
        Ok(r) => Some(r),
        Err(e) => {
            log::error!(
                "the bundled trajectory refiner cannot be loaded ({e}); using coarse trajectories"
            );
            None
        }
    }
}

/// A predictor that can be moved to the worker thread.
pub type BoxedPredictor = Box<dyn FlowPredictor + Send>;

/// The flow worker.
pub struct FlowWorker {
    name: String,
    #[cfg(not(target_arch = "wasm32"))]
    tx: std::sync::mpsc::Sender<FlowJob>,
    #[cfg(not(target_arch = "wasm32"))]
    rx: std::sync::mpsc::Receiver<FlowResult>,
    /// The predictor, shared with the thread so a new thread can be started if one dies.
    #[cfg(not(target_arch = "wasm32"))]
    predictor: Arc<std::sync::Mutex<BoxedPredictor>>,
    #[cfg(not(target_arch = "wasm32"))]
    repaint: Arc<dyn Fn() + Send + Sync>,
    /// The latest failure (a job that panicked, a thread restarted), for the UI.
    last_failure: Option<String>,
    /// How many times the worker thread was started again.
    restarts: u32,
    #[cfg(target_arch = "wasm32")]
    models: StagedLoad<WebModels>,
    #[cfg(target_arch = "wasm32")]
    pending: Vec<FlowJob>,
    /// Why the model meant for this worker could not be used (taken once by the app).
    load_warning: Option<String>,
    /// Newest generation submitted and received per slot; busy while they differ.
    submitted: std::collections::BTreeMap<FlowSlot, u64>,
    received: std::collections::BTreeMap<FlowSlot, u64>,
}

impl FlowWorker {
    /// Starts a worker around `predictor`; `repaint` wakes the UI when a result is ready.
    pub fn new(predictor: BoxedPredictor, repaint: impl Fn() + Send + Sync + 'static) -> Self {
        let name = predictor.name();
        #[cfg(not(target_arch = "wasm32"))]
        {
            let predictor = Arc::new(std::sync::Mutex::new(predictor));
            let repaint: Arc<dyn Fn() + Send + Sync> = Arc::new(repaint);
            let (tx, rx, spawn_error) = Self::spawn(predictor.clone(), repaint.clone());
            Self {
                name,
                tx,
                rx,
                predictor,
                repaint,
                last_failure: spawn_error,
                load_warning: None,
                restarts: 0,
                submitted: Default::default(),
                received: Default::default(),
            }
        }
        #[cfg(target_arch = "wasm32")]
        {
            let _ = repaint;
            Self::on_the_web(
                name,
                StagedLoad::ready(WebModels {
                    predictor,
                    refiner: load_refiner(),
                }),
            )
        }
    }

    /// The web's worker: `models` run in the UI thread's frames, a few jobs each.
    #[cfg(target_arch = "wasm32")]
    fn on_the_web(name: String, models: StagedLoad<WebModels>) -> Self {
        Self {
            name,
            models,
            pending: Vec::new(),
            load_warning: None,
            last_failure: None,
            restarts: 0,
            submitted: Default::default(),
            received: Default::default(),
        }
    }

    /// A worker whose predictor comes from `load`, which also says why it fell back (e.g. to the
    /// arrow baseline; see [`Self::take_load_warning`]). Natively `load` runs now; on the web it
    /// runs in the first frame at least [`STAGED_LOAD_DELAY`] after the first, before that frame's
    /// predictions ([`StagedLoad`]), so the page's first frame does not wait for the checkpoints;
    /// and not before `ready` says that what `load` needs has arrived (the downloaded checkpoint,
    /// `crate::web_models`). Natively `ready` is not asked.
    pub fn new_deferred_until(
        ready: impl Fn() -> bool + 'static,
        load: impl FnOnce() -> (BoxedPredictor, Option<String>) + 'static,
        repaint: impl Fn() + Send + Sync + 'static,
    ) -> Self {
        #[cfg(not(target_arch = "wasm32"))]
        {
            let _ = ready;
            let (predictor, warning) = load();
            let mut worker = Self::new(predictor, repaint);
            worker.load_warning = warning;
            worker
        }
        #[cfg(target_arch = "wasm32")]
        {
            let _ = repaint;
            Self::on_the_web(
                "loading…".into(),
                StagedLoad::deferred_until(ready, move || {
                    let (predictor, warning) = load();
                    let refiner = load_refiner();
                    (WebModels { predictor, refiner }, warning)
                }),
            )
        }
    }

    /// Whether the models are loaded (on the web they load after the first frame).
    #[cfg(target_arch = "wasm32")]
    pub fn models_loaded(&self) -> bool {
        self.models.get().is_some()
    }

    /// Why the predictor is not the one meant (once; the app shows it as an error).
    pub fn take_load_warning(&mut self) -> Option<String> {
        self.load_warning.take()
    }

    /// Starts a worker thread; the error says why it could not start.
    #[cfg(not(target_arch = "wasm32"))]
    #[allow(clippy::type_complexity)]
    fn spawn(
        predictor: Arc<std::sync::Mutex<BoxedPredictor>>,
        repaint: Arc<dyn Fn() + Send + Sync>,
    ) -> (
        std::sync::mpsc::Sender<FlowJob>,
        std::sync::mpsc::Receiver<FlowResult>,
        Option<String>,
    ) {
        let (tx, job_rx) = std::sync::mpsc::channel::<FlowJob>();
        let (result_tx, rx) = std::sync::mpsc::channel::<FlowResult>();
        let spawned = std::thread::Builder::new()
            .name("flow-worker".into())
            .spawn(move || {
                let refiner = load_refiner();
                while let Ok(first) = job_rx.recv() {
                    let mut jobs = vec![first];
                    jobs.extend(job_rx.try_iter());
                    for job in newest_per_slot(jobs) {
                        // A poisoned lock only means an earlier job panicked; the predictor is
                        // immutable during prediction, so it is still usable.
                        let guard = predictor.lock().unwrap_or_else(|p| p.into_inner());
                        let result = run_job_guarded(guard.as_ref(), refiner.as_ref(), job);
                        drop(guard);
                        if result_tx.send(result).is_err() {
                            return;
                        }
                        repaint();
                    }
                }
            });
        let error = spawned
            .err()
            .map(|e| format!("cannot start the flow worker thread: {e}"));
        if let Some(e) = &error {
            log::error!("{e}");
        }
        (tx, rx, error)
    }

    /// The latest failure of the worker (a job that panicked, a restart), if any.
    pub fn last_failure(&self) -> Option<&str> {
        self.last_failure.as_deref()
    }

    /// How many times the worker thread was started again after it stopped.
    pub fn restarts(&self) -> u32 {
        self.restarts
    }

    /// The predictor, shared with the worker thread (for work that predicts beside it, e.g. the
    /// Rerun recording's replay of the edit history); hold its lock only briefly.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn shared_predictor(&self) -> Arc<std::sync::Mutex<BoxedPredictor>> {
        self.predictor.clone()
    }

    /// The predictor's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Queues a job.
    pub fn submit(&mut self, job: FlowJob) {
        self.submitted.insert(job.slot, job.generation);
        #[cfg(not(target_arch = "wasm32"))]
        if let Err(std::sync::mpsc::SendError(job)) = self.tx.send(job) {
            // The thread is gone: start a new one, say so, and give it the job.
            log::error!("the flow worker has stopped; starting it again");
            let (tx, rx, error) = Self::spawn(self.predictor.clone(), self.repaint.clone());
            self.tx = tx;
            self.rx = rx;
            self.restarts += 1;
            self.last_failure = Some(
                error.unwrap_or_else(|| "the flow worker had stopped and was started again".into()),
            );
            if self.tx.send(job).is_err() {
                self.last_failure = Some("the flow worker cannot be started".into());
            }
        }
        #[cfg(target_arch = "wasm32")]
        self.pending.push(job);
    }

    /// True while jobs are queued or running.
    pub fn busy(&self) -> bool {
        self.submitted
            .iter()
            .any(|(slot, g)| self.received.get(slot).is_none_or(|r| r < g))
    }

    fn mark_received(&mut self, results: &[FlowResult]) {
        for r in results {
            if let Err(e) = &r.tracks {
                if e.starts_with(PANIC_PREFIX) {
                    self.last_failure = Some(format!("{} ({}): {e}", r.episode_id, r.slot.label()));
                }
            }
            let e = self.received.entry(r.slot).or_insert(0);
            *e = (*e).max(r.generation);
        }
    }

    /// Collects finished results (on the web: runs at most one pending job per slot now).
    pub fn poll(&mut self) -> Vec<FlowResult> {
        #[cfg(not(target_arch = "wasm32"))]
        let results: Vec<FlowResult> = self.rx.try_iter().collect();
        #[cfg(target_arch = "wasm32")]
        let results: Vec<FlowResult> = {
            let (results, loaded) = match self.models.step() {
                StageStep::Waiting => (Vec::new(), None),
                StageStep::Ready(m, note) => {
                    let jobs = newest_per_slot(std::mem::take(&mut self.pending));
                    let results = jobs
                        .into_iter()
                        .map(|j| run_job_guarded(m.predictor.as_ref(), m.refiner.as_ref(), j))
                        .collect();
                    (results, note)
                }
            };
            if let Some(warning) = loaded {
                self.load_warning = warning;
                if let Some(m) = self.models.get() {
                    self.name = m.predictor.name();
                }
            }
            results
        };
        self.mark_received(&results);
        results
    }

    /// Blocks until a result arrives or `timeout` passes (tests and the CLI only).
    #[cfg(not(target_arch = "wasm32"))]
    pub fn wait(&mut self, timeout: std::time::Duration) -> Option<FlowResult> {
        let r = self.rx.recv_timeout(timeout).ok();
        if let Some(r) = &r {
            self.mark_received(std::slice::from_ref(r));
        }
        r
    }
}

/// The web's models: the flow predictor and the trajectory refiner.
#[cfg(target_arch = "wasm32")]
struct WebModels {
    predictor: BoxedPredictor,
    refiner: Option<RefineDecoder>,
}

/// What one [`StagedLoad::step`] did.
#[cfg_attr(not(target_arch = "wasm32"), allow(dead_code))]
pub(crate) enum StageStep<'a, T, W> {
    /// Not loaded yet: this frame is drawn without it.
    Waiting,
    /// Loaded; the loader's note only in the step that loaded it.
    Ready(&'a mut T, Option<W>),
}

/// A value loaded after the first frame: the first step only waits (so the first frame is drawn
/// without it), and the first step at least [`STAGED_LOAD_DELAY`] after it (and once the loader's
/// input has arrived, [`Self::deferred_until`]) runs the loader and hands the value out, as do all
/// later ones. The delay lets the browser show the first frame
/// before the loading frame starts (a frame requested at once can follow it without a break).
#[cfg_attr(not(target_arch = "wasm32"), allow(dead_code))]
pub(crate) struct StagedLoad<T, W = Option<String>> {
    stage: Stage<T, W>,
}

/// See [`StagedLoad`].
#[cfg_attr(not(target_arch = "wasm32"), allow(dead_code))]
pub(crate) const STAGED_LOAD_DELAY: std::time::Duration = std::time::Duration::from_millis(100);

#[cfg_attr(not(target_arch = "wasm32"), allow(dead_code))]
enum Stage<T, W> {
    FirstFrame(Loader<T, W>),
    Due(Loader<T, W>, web_time::Instant),
    Ready(T),
    /// Only within a step.
    Taken,
}

/// What a [`StagedLoad`] runs, and when it may.
#[cfg_attr(not(target_arch = "wasm32"), allow(dead_code))]
struct Loader<T, W> {
    /// Whether what the loader needs has arrived (e.g. a checkpoint being downloaded).
    ready: Box<dyn Fn() -> bool>,
    load: Box<dyn FnOnce() -> (T, W)>,
}

#[cfg_attr(not(target_arch = "wasm32"), allow(dead_code))]
impl<T, W> StagedLoad<T, W> {
    /// Loaded after the first frame, and not before `ready` says what `load` needs has arrived.
    pub fn deferred_until(
        ready: impl Fn() -> bool + 'static,
        load: impl FnOnce() -> (T, W) + 'static,
    ) -> Self {
        Self {
            stage: Stage::FirstFrame(Loader {
                ready: Box::new(ready),
                load: Box::new(load),
            }),
        }
    }

    /// Already loaded.
    pub fn ready(value: T) -> Self {
        Self {
            stage: Stage::Ready(value),
        }
    }

    /// The value once loaded.
    pub fn get(&self) -> Option<&T> {
        match &self.stage {
            Stage::Ready(v) => Some(v),
            _ => None,
        }
    }

    /// One frame's step (see the type).
    pub fn step(&mut self) -> StageStep<'_, T, W> {
        self.step_at(web_time::Instant::now())
    }

    /// [`Self::step`] at `now`.
    pub fn step_at(&mut self, now: web_time::Instant) -> StageStep<'_, T, W> {
        let note = match std::mem::replace(&mut self.stage, Stage::Taken) {
            Stage::FirstFrame(load) => {
                self.stage = Stage::Due(load, now + STAGED_LOAD_DELAY);
                return StageStep::Waiting;
            }
            Stage::Due(load, due) if now < due || !(load.ready)() => {
                self.stage = Stage::Due(load, due);
                return StageStep::Waiting;
            }
            Stage::Due(load, _) => {
                let (value, note) = (load.load)();
                self.stage = Stage::Ready(value);
                Some(note)
            }
            other => {
                self.stage = other;
                None
            }
        };
        match &mut self.stage {
            Stage::Ready(v) => StageStep::Ready(v, note),
            _ => StageStep::Waiting,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_staged_load_waits_past_the_first_frame_then_loads_once_and_hands_out() {
        let calls = std::rc::Rc::new(std::cell::Cell::new(0));
        let c = calls.clone();
        let mut staged: StagedLoad<u32, &str> = StagedLoad::deferred_until(
            || true,
            move || {
                c.set(c.get() + 1);
                (7, "fell back")
            },
        );
        let t0 = web_time::Instant::now();
        assert!(matches!(staged.step_at(t0), StageStep::Waiting));
        assert_eq!(calls.get(), 0, "the first frame must not load");
        assert!(staged.get().is_none());
        let early = t0 + STAGED_LOAD_DELAY / 2;
        assert!(matches!(staged.step_at(early), StageStep::Waiting));
        assert_eq!(
            calls.get(),
            0,
            "a frame right after the first must not load"
        );
        match staged.step_at(t0 + STAGED_LOAD_DELAY) {
            StageStep::Ready(v, note) => {
                assert_eq!((*v, note), (7, Some("fell back")));
                *v += 1;
            }
            StageStep::Waiting => panic!("the first step after the delay loads"),
        }
        assert_eq!(calls.get(), 1);
        for _ in 0..3 {
            match staged.step() {
                StageStep::Ready(v, None) => *v += 1,
                _ => panic!("loaded values are handed out, the note only once"),
            }
        }
        assert_eq!(staged.get(), Some(&11));
        assert_eq!(calls.get(), 1, "the loader runs once");
        let mut ready: StagedLoad<u32, ()> = StagedLoad::ready(3);
        assert!(matches!(ready.step(), StageStep::Ready(3, None)));
    }

    #[test]
    fn a_staged_load_that_waits_for_its_input_loads_in_the_first_step_after_it_arrives() {
        let arrived = std::rc::Rc::new(std::cell::Cell::new(false));
        let calls = std::rc::Rc::new(std::cell::Cell::new(0));
        let (a, c) = (arrived.clone(), calls.clone());
        let mut staged: StagedLoad<u32, ()> = StagedLoad::deferred_until(
            move || a.get(),
            move || {
                c.set(c.get() + 1);
                (5, ())
            },
        );
        let t0 = web_time::Instant::now();
        assert!(matches!(staged.step_at(t0), StageStep::Waiting));
        // Well past the delay, but the input is still downloading.
        for k in 1..5 {
            let now = t0 + STAGED_LOAD_DELAY * (10 * k);
            assert!(matches!(staged.step_at(now), StageStep::Waiting));
        }
        assert_eq!(calls.get(), 0, "nothing loads before its input arrives");
        arrived.set(true);
        assert!(matches!(
            staged.step_at(t0 + STAGED_LOAD_DELAY * 60),
            StageStep::Ready(5, Some(()))
        ));
        assert_eq!(calls.get(), 1);
        // An input that arrives before the first frame still waits for the delay.
        let mut early: StagedLoad<u32, ()> = StagedLoad::deferred_until(|| true, || (1, ()));
        assert!(matches!(early.step_at(t0), StageStep::Waiting));
        assert!(matches!(
            early.step_at(t0 + STAGED_LOAD_DELAY / 2),
            StageStep::Waiting
        ));
        assert!(matches!(
            early.step_at(t0 + STAGED_LOAD_DELAY),
            StageStep::Ready(1, Some(()))
        ));
    }

    #[test]
    fn a_deferred_worker_loads_natively_at_once_and_keeps_the_loaders_warning_without_asking_ready()
    {
        let mut w = FlowWorker::new_deferred_until(
            || false,
            || {
                (
                    Box::new(lilac_core::baselines::ArrowBaseline) as BoxedPredictor,
                    Some("no model; using the arrow baseline".to_string()),
                )
            },
            || {},
        );
        assert_eq!(w.name(), lilac_core::baselines::ArrowBaseline.name());
        assert_eq!(
            w.take_load_warning().as_deref(),
            Some("no model; using the arrow baseline")
        );
        assert_eq!(w.take_load_warning(), None, "taken once");
    }

    /// A job on a 4 × 4 image with one query point and no arrow.
    fn test_job(rgb: &Arc<RgbImage>, generation: u64, slot: FlowSlot) -> FlowJob {
        FlowJob {
            generation,
            slot,
            episode_id: "e".into(),
            rgb: rgb.clone(),
            camera: PinholeCamera::centred(4, 4, 4.0),
            instruction: String::new(),
            arrow: None,
            arrow_trusted: false,
            query_points: vec![[1.0, 1.0]],
            horizon: 8,
            depth: None,
            world_from_camera: None,
            triage: None,
            mllm_bbox: None,
        }
    }

    #[test]
    fn newest_job_per_slot_wins() {
        let rgb = Arc::new(RgbImage::new(4, 4));
        let job = |generation, slot| test_job(&rgb, generation, slot);
        let kept = newest_per_slot(vec![
            job(1, FlowSlot::Edited),
            job(3, FlowSlot::Edited),
            job(2, FlowSlot::Mllm),
            job(2, FlowSlot::Edited),
        ]);
        assert_eq!(kept.len(), 2);
        assert_eq!((kept[0].slot, kept[0].generation), (FlowSlot::Mllm, 2));
        assert_eq!((kept[1].slot, kept[1].generation), (FlowSlot::Edited, 3));
    }

    #[test]
    fn a_job_with_triage_drops_an_arrow_off_the_image_and_says_so() {
        use lilac_core::triage::{TriageConfig, TriageDecision};
        let rgb = Arc::new(RgbImage::new(4, 4));
        let mut job = test_job(&rgb, 1, FlowSlot::Mllm);
        job.instruction = "push the cup left".into();
        job.arrow = Some(lilac_core::visual_prompt::Arrow::new(
            [1.0, 1.0],
            [900.0, 1.0],
        ));
        let baseline = lilac_core::baselines::ArrowBaseline;
        let plain = run_job(&baseline, None, job.clone());
        assert_eq!(plain.triage, None);
        let moved = plain.tracks.unwrap();
        assert!(
            moved[7][0][0] > 100.0,
            "the arrow baseline follows the arrow"
        );
        job.triage = Some(TriageConfig::CHOSEN);
        let triaged = run_job(&baseline, None, job);
        assert_eq!(triaged.triage, Some(TriageDecision::Dropped));
        // Without the arrow the arrow baseline keeps the points where they are.
        assert_eq!(triaged.tracks.unwrap()[7][0], [1.0, 1.0]);
    }

    /// Panics on its first prediction, then predicts the query points standing still.
    struct PanicsOnce(std::sync::atomic::AtomicBool);

    impl FlowPredictor for PanicsOnce {
        fn name(&self) -> String {
            "panics-once".into()
        }
        fn predict(
            &self,
            query: &lilac_core::flow::FlowQuery<'_>,
        ) -> Result<Tracks, lilac_core::flow::FlowError> {
            if !self.0.swap(true, std::sync::atomic::Ordering::SeqCst) {
                panic!("attempt to add with overflow");
            }
            Ok(vec![query.query_points.to_vec(); query.horizon])
        }
    }

    #[cfg(not(target_arch = "wasm32"))]
    #[test]
    fn a_panicking_job_is_reported_and_the_worker_goes_on() {
        let rgb = Arc::new(RgbImage::new(4, 4));
        let job = |generation| test_job(&rgb, generation, FlowSlot::Edited);
        let mut w = FlowWorker::new(
            Box::new(PanicsOnce(std::sync::atomic::AtomicBool::new(false))),
            || {},
        );
        w.submit(job(1));
        let r = w.wait(std::time::Duration::from_secs(60)).unwrap();
        let e = r.tracks.unwrap_err();
        assert!(e.starts_with(PANIC_PREFIX) && e.contains("overflow"), "{e}");
        assert!(!w.busy());
        assert!(w.last_failure().unwrap().contains("overflow"));
        w.submit(job(2));
        let r = w.wait(std::time::Duration::from_secs(60)).unwrap();
        assert_eq!(r.tracks.unwrap().len(), 8);
        assert_eq!(w.restarts(), 0);
    }
}
