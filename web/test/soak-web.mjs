// The booth soak (run by scripts/soak-web.sh): kiosk mode in headless Chromium for --minutes, the
// attract loop sped up (--cycle-s per cycle, --idle-s of idle before it), with a scripted visitor
// every --visit-every-s (a tap that wakes the booth, drags of the end handle). Every --sample-s it
// samples the wasm memory (the module's linear memory) and the JS heap (CDP's JSHeapUsedSize) and
// prints one line; at the end the series' first, max and last, and a JSON line. For each visit it
// prints how long the tap took to wake the booth (the app's wake-up counter) and how long after the
// visitor's last touch the attract loop came back (it must, after --idle-s and at most a frame),
// and whether its drags regenerated the flow. --shots DIR keeps a screenshot after the first visit.
import puppeteer from "puppeteer-core";
import { CHROMIUM_ARGS, chromiumPath, opt } from "./cli.mjs";

const url = opt("url");
const chromium = chromiumPath();
const minutes = Number(opt("minutes", "30"));
const cycleS = Number(opt("cycle-s", "10"));
const idleS = Number(opt("idle-s", "10"));
const sampleS = Number(opt("sample-s", "60"));
const visitEveryS = Number(opt("visit-every-s", "150"));
const shots = opt("shots", "");
let shotTaken = false;
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const t0 = Date.now();
const elapsedS = () => (Date.now() - t0) / 1000;

const browser = await puppeteer.launch({
  executablePath: chromium,
  headless: true,
  args: CHROMIUM_ARGS,
  protocolTimeout: 120_000,
});
const problems = [];
const page = await browser.newPage();
await page.setViewport({ width: 1280, height: 800, hasTouch: true });
page.on("console", (m) => m.type() === "error" && problems.push(m.text()));
page.on("pageerror", (e) => problems.push(e.message));
await page.goto(new URL(`./?kiosk&idle_s=${idleS}&attract_cycle_s=${cycleS}`, url).href, { waitUntil: "load", timeout: 60_000 });
await page.waitForFunction(() => window.lilacTest && window.lilacTest.frames > 0 && window.lilacWasm, { timeout: 60_000, polling: 100 });

async function sample() {
  const m = await page.metrics();
  const s = await page.evaluate(() => ({
    wasm: window.lilacWasm.memory.buffer.byteLength,
    frames: window.lilacTest.frames,
    regen: window.lilacTest.flowRegenerations,
    cycles: window.lilacTest.attractCycles,
    wakeUps: window.lilacTest.wakeUps,
    kiosk: window.lilacTest.kiosk,
    errors: window.lilacTest.errors.length,
  }));
  return { t_s: Math.round(elapsedS()), wasmMB: s.wasm / 1e6, jsHeapMB: m.JSHeapUsedSize / 1e6, ...s };
}

const visitLog = [];
async function visitor() {
  const v = { start_s: Math.round(elapsedS()) };
  const { wakeUps: before, kiosk: phase } = await page.evaluate(() => ({ wakeUps: window.lilacTest.wakeUps, kiosk: window.lilacTest.kiosk }));
  v.phase = phase;
  const tapped = Date.now();
  await page.touchscreen.tap(640, 320);
  v.woke = await page
    .waitForFunction((n, p) => window.lilacTest.wakeUps > n || (p === "visitor" && window.lilacTest.kiosk === "visitor"), { timeout: 60_000, polling: 100 }, before, phase)
    .then(() => true, () => false);
  v.wake_s = (Date.now() - tapped) / 1000;
  await sleep(500);
  // Three drags of the end handle, each event in its own frame (a slow frame that takes a whole
  // drag at once reads it as a tap); each must regenerate the flow.
  const regenBefore = await page.evaluate(() => window.lilacTest.flowRegenerations);
  const inFrame = async (action) => {
    const f = await page.evaluate(() => window.lilacTest.frames);
    await action();
    await page.waitForFunction((n) => window.lilacTest.frames > n, { timeout: 15_000, polling: 20 }, f).catch(() => {});
  };
  for (let i = 0; i < 3; i++) {
    const h = await page.evaluate(() => window.lilacTest.endHandle);
    if (!h) break;
    await inFrame(() => page.touchscreen.touchStart(h.x, h.y));
    for (let k = 1; k <= 4; k++) await inFrame(() => page.touchscreen.touchMove(h.x + 6 * k * (i % 2 ? -1 : 1), h.y + 4 * k));
    await inFrame(() => page.touchscreen.touchEnd());
  }
  // The last touch was acknowledged by the page (a frame came after it): nobody touches the
  // screen from now on.
  const left = Date.now();
  v.regenerated = await page
    .waitForFunction((n) => window.lilacTest.flowRegenerations > n, { timeout: 30_000, polling: 100 }, regenBefore)
    .then(() => true, () => false);
  if (shots && !shotTaken) {
    shotTaken = true;
    await page.screenshot({ path: `${shots}/soak-visitor-after-drags.png` });
  }
  v.visit_s = (left - tapped) / 1000;
  v.back = await page
    .waitForFunction(() => window.lilacTest.kiosk === "attract", { timeout: (idleS + 120) * 1000, polling: 100 })
    .then(() => true, () => false);
  v.back_s = (Date.now() - left) / 1000;
  visitLog.push(v);
  console.log(`visit at t=${v.start_s} s (booth in ${v.phase}): ${v.woke ? `woke in ${v.wake_s.toFixed(1)} s` : "DID NOT WAKE"}, visit ${v.visit_s.toFixed(1)} s, drags ${v.regenerated ? "regenerated the flow" : "DID NOT REGENERATE THE FLOW"}, ${v.back ? `attract loop back ${v.back_s.toFixed(1)} s after the last touch` : `NO ATTRACT LOOP within ${idleS + 120} s`}`);
}

// Sampling and the scripted visitor run side by side, so a slow visit never delays a sample.
const series = [];
const end = t0 + minutes * 60 * 1000;
const sampler = (async () => {
  for (let k = 0; Date.now() < end; k++) {
    const s = await sample();
    series.push(s);
    console.log(`t=${String(s.t_s).padStart(5)} s  wasm ${s.wasmMB.toFixed(1)} MB  JS heap ${s.jsHeapMB.toFixed(1)} MB  frames ${s.frames}  flow regenerations ${s.regen}  attract cycles ${s.cycles}  ${s.kiosk}  errors ${s.errors}`);
    const next = t0 + (k + 1) * sampleS * 1000;
    await sleep(Math.max(0, Math.min(next, end) - Date.now()));
  }
})();
const visits = (async () => {
  let visitsDone = 0;
  for (let k = 1; ; k++) {
    const next = t0 + k * visitEveryS * 1000;
    if (next >= end) break;
    if (Date.now() > next) continue; // the previous visit ran over this one's time
    await sleep(Math.max(0, next - Date.now()));
    await visitor();
    visitsDone++;
  }
  return visitsDone;
})();
const visitsDone = await visits;
await sampler;
const woke = visitLog.filter((v) => v.woke).length, back = visitLog.filter((v) => v.back);
const regenerated = visitLog.filter((v) => v.regenerated).length;
const backS = back.map((v) => v.back_s).sort((a, b) => a - b);
console.log(`scripted visits: ${visitsDone}; woke the booth: ${woke}; drags regenerated the flow: ${regenerated}; attract loop came back after: ${back.length}` +
  (backS.length ? ` (after the last touch: median ${backS[Math.floor(backS.length / 2)].toFixed(1)} s, max ${backS[backS.length - 1].toFixed(1)} s; idle time ${idleS} s)` : ""));
series.push(await sample());
const stat = (k) => ({ first: series[0][k], max: Math.max(...series.map((s) => s[k])), last: series[series.length - 1][k] });
const w = stat("wasmMB"), j = stat("jsHeapMB");
console.log(`wasm memory MB: first ${w.first.toFixed(1)}, max ${w.max.toFixed(1)}, last ${w.last.toFixed(1)}`);
console.log(`JS heap MB:     first ${j.first.toFixed(1)}, max ${j.max.toFixed(1)}, last ${j.last.toFixed(1)}`);
const last = series[series.length - 1];
console.log(`attract cycles in all: ${last.cycles}; wake-ups: ${last.wakeUps}; samples in the attract loop: ${series.filter((x) => x.kiosk === "attract").length} of ${series.length}`);
console.log(`console/page errors: ${problems.length}${problems.length ? ": " + problems.slice(0, 5).join("; ") : ""}`);
console.log(JSON.stringify({ minutes, cycleS, series }));
await browser.close();
process.exit(problems.length || woke < visitLog.length || regenerated < visitLog.length || back.length < visitLog.length ? 1 : 0);
