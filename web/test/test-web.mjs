// The browser test of the web build (run by scripts/test-web.sh, which serves web/dist on
// 127.0.0.1): headless Chromium through puppeteer-core.
//
// 1. The app page: waits for the first frame (prints its time), checks the screenshot is not blank,
//    drags the arrow's end handle with touch events and then with mouse events, and checks after
//    each drag that the flow was regenerated (window.lilacTest.flowRegenerations, set by the app)
//    and the handle followed; prints the flow times the app measured (wasm clock).
// 2. `?renderer=webgl`: the override reaches wgpu (the backend is GL); on that page the first
//    download of the flow checkpoint fails (a dropped network) and the app's retry loads it.
// 3. Kiosk mode (`?kiosk&idle_s=..&attract_cycle_s=..`): the first screen, the attract loop after
//    the idle time, a touch that wakes it up on the first scene (the app's wake-up counter), a
//    finger resting longer than the idle time that does not start the attract loop, a touch drag
//    of the big handle, and the attract loop coming back after the visitor left.
// Throughout: no console error, no page error, no failed or 4xx/5xx request.
//
// Only waiting is retried (waitForFunction with generous timeouts); every step fails with a message
// saying what it waited for and what the page showed. A whole-test timeout stops a hung browser.
//
// Usage: node test-web.mjs --url http://127.0.0.1:PORT/ [--chromium PATH] [--shots DIR]
//        [--bench N] [--timeout-s S] [--skip-kiosk]
import fs from "node:fs";
import path from "node:path";
import puppeteer from "puppeteer-core";
import { CHROMIUM_ARGS, chromiumPath, flag, opt } from "./cli.mjs";
import { imageStats } from "./png.mjs";

const url = opt("url");
const chromium = chromiumPath();
const shots = opt("shots", process.env.LILAC_WEB_SHOTS || "");
const benchDrags = Number(opt("bench", "0"));
const timeoutS = Number(opt("timeout-s", "600"));
if (!url) {
  console.error("usage: node test-web.mjs --url http://127.0.0.1:PORT/");
  process.exit(2);
}

const t0 = Date.now();
const log = (...m) => console.log(`[${((Date.now() - t0) / 1000).toFixed(1).padStart(6)} s]`, ...m);
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
class TestFailure extends Error {}
const fail = (m) => {
  throw new TestFailure(m);
};

const VIEWPORT = { width: 1280, height: 800, hasTouch: true };
const problems = [];
let browser;
const watchdog = setTimeout(async () => {
  console.error(`FAIL: the whole test ran past its ${timeoutS} s limit`);
  try {
    await browser?.close();
  } finally {
    process.exit(1);
  }
}, timeoutS * 1000);

/// Opens the app at `query`. With `failFirst` (a RegExp), the first request whose URL matches it
/// fails as a network error would (that one failure, and the browser's console error about it, are
/// expected; the page's `aborted` list records it).
async function openPage(query, { failFirst } = {}) {
  const page = await browser.newPage();
  await page.setViewport(VIEWPORT);
  page.aborted = [];
  if (failFirst) {
    await page.setRequestInterception(true);
    page.on("request", (r) => {
      if (page.aborted.length === 0 && failFirst.test(r.url())) {
        page.aborted.push(r.url());
        r.abort("internetdisconnected");
      } else r.continue();
    });
  }
  const expected = (text) => page.aborted.length > 0 && /ERR_INTERNET_DISCONNECTED/.test(text);
  page.on("console", (m) => {
    if (m.type() === "error" && !expected(m.text())) problems.push(`console error on ${query || "/"}: ${m.text()}`);
    else if (m.type() === "warn" || m.type() === "warning") log(`console warning: ${m.text()}`);
  });
  page.on("pageerror", (e) => problems.push(`page error on ${query || "/"}: ${e.message}`));
  page.on("requestfailed", (r) => {
    if (!(page.aborted.includes(r.url()) && expected(r.failure()?.errorText ?? ""))) problems.push(`request failed: ${r.url()} (${r.failure()?.errorText})`);
  });
  page.on("response", (r) => {
    if (r.status() >= 400) problems.push(`HTTP ${r.status()} for ${r.url()}`);
  });
  // Records when the app's first frame was published (performance.now(), from navigation start).
  await page.evaluateOnNewDocument(() => {
    const poll = () => {
      if (window.lilacTest && window.lilacTest.frames > 0) window.lilacFirstFrameMs = performance.now();
      else requestAnimationFrame(poll);
    };
    requestAnimationFrame(poll);
  });
  const wall = Date.now();
  await page.goto(new URL(query, url).href, { waitUntil: "load", timeout: 60_000 });
  return { page, wall };
}

/// Waits (polling) until `fn(state)` holds for window.lilacTest; fails naming `what` otherwise.
async function waitFor(page, what, fn, arg, timeoutMs = 60_000) {
  try {
    await page.waitForFunction(fn, { timeout: timeoutMs, polling: 50 }, arg);
  } catch (e) {
    const state = await page.evaluate(() => JSON.stringify(window.lilacTest ?? null)).catch(() => "?");
    const loading = await page.evaluate(() => document.getElementById("loading")?.textContent ?? "").catch(() => "");
    fail(`timed out after ${timeoutMs / 1000} s waiting for ${what}; lilacTest = ${state.slice(0, 600)}${loading ? `; page says "${loading}"` : ""}`);
  }
}

const state = (page) => page.evaluate(() => JSON.parse(JSON.stringify(window.lilacTest)));

async function screenshotCheck(page, name) {
  // Not beyond the viewport: that path overrides the device metrics and drops touch emulation.
  const png = await page.screenshot({ type: "png", captureBeyondViewport: false });
  await page.setViewport(VIEWPORT);
  if (shots) {
    fs.mkdirSync(shots, { recursive: true });
    fs.writeFileSync(path.join(shots, `${name}.png`), png);
  }
  const s = imageStats(png);
  log(`screenshot ${name}: ${s.width}x${s.height}, ${s.distinctColours} colours, luminance std ${s.lumaStd.toFixed(1)}`);
  if (s.distinctColours < 64 || s.lumaStd < 5) fail(`screenshot ${name} looks blank (${s.distinctColours} colours, luminance std ${s.lumaStd.toFixed(1)})`);
}

/// Drags the end handle by (dx, dy) CSS px with the mouse or a finger; returns the state after the
/// flow was regenerated and the handle followed.
async function dragEndHandle(page, how, dx, dy) {
  // Start from a settled app: no prediction queued, and past egui's double-click window.
  await waitFor(page, `the flow worker to be idle before the ${how} drag`, () => !window.lilacTest.flowBusy);
  await sleep(500);
  const before = await state(page);
  if (!before.endHandle) fail(`no end handle to drag (${how})`);
  const { x, y } = before.endHandle;
  const steps = 6;
  // Each step waits for the app to draw a frame: a press, moves and a release that all land in
  // one frame read as a click, not a drag (frames are slow on a software renderer).
  const step = async (action) => {
    const f = await page.evaluate(() => window.lilacTest.frames);
    await action();
    await page
      .waitForFunction((n) => window.lilacTest.frames > n, { timeout: 15_000, polling: 20 }, f)
      .catch(() => log(`no frame within 15 s after a ${how} event; going on`));
  };
  if (how === "mouse") {
    await page.mouse.move(x, y);
    await step(() => page.mouse.down());
    for (let i = 1; i <= steps; i++) await step(() => page.mouse.move(x + (dx * i) / steps, y + (dy * i) / steps));
    await step(() => page.mouse.up());
  } else {
    // Frame by frame as with the mouse: a slow frame that takes the touch start, the moves and
    // the end together reads as a tap, and the booth then falls asleep with the flow unchanged.
    await step(() => page.touchscreen.touchStart(x, y));
    for (let i = 1; i <= steps; i++) await step(() => page.touchscreen.touchMove(x + (dx * i) / steps, y + (dy * i) / steps));
    await step(() => page.touchscreen.touchEnd());
  }
  await waitFor(
    page,
    `the flow to be regenerated after the ${how} drag`,
    (a) => {
      const t = window.lilacTest;
      return t && t.flowRegenerations > a.n && t.endHandle && Math.hypot(t.endHandle.x - a.x, t.endHandle.y - a.y) < 6;
    },
    { n: before.flowRegenerations, x: x + dx, y: y + dy },
  );
  const after = await state(page);
  log(`${how} drag: end handle (${x.toFixed(0)}, ${y.toFixed(0)}) → (${after.endHandle.x.toFixed(0)}, ${after.endHandle.y.toFixed(0)}), flow regenerations ${before.flowRegenerations} → ${after.flowRegenerations}, last flow ${after.lastFlowMs?.toFixed(1)} ms`);
  return after;
}

const pct = (xs, p) => {
  const s = [...xs].sort((a, b) => a - b);
  return s.length ? s[Math.min(s.length - 1, Math.floor((p / 100) * s.length))] : NaN;
};

async function main() {
  browser = await puppeteer.launch({
    executablePath: chromium,
    headless: true,
    args: CHROMIUM_ARGS,
  });
  log(`browser ${await browser.version()}`);

  // 1. The app.
  const { page } = await openPage("./");
  await waitFor(page, "the first frame with the arrow", () => window.lilacTest && window.lilacTest.frames > 0 && window.lilacTest.endHandle);
  // The app's own stamp (performance.now() when it published its first frame) where it has one.
  const firstFrameMs = await page.evaluate(() => window.lilacTest.firstFrameMs ?? window.lilacFirstFrameMs);
  const s0 = await state(page);
  log(`first frame ${(firstFrameMs / 1000).toFixed(2)} s after navigation start (backend ${s0.backend})`);
  if (s0.errors.length) fail(`the app shows errors: ${s0.errors.join("; ")}`);
  await waitFor(page, "the first flow predictions", () => window.lilacTest.flowRegenerations > 0);
  await screenshotCheck(page, "app");
  await dragEndHandle(page, "touch", -30, 20);
  const afterMouse = await dragEndHandle(page, "mouse", 40, 25);
  if (afterMouse.errors.length) fail(`the app shows errors after the drags: ${afterMouse.errors.join("; ")}`);
  await screenshotCheck(page, "app-after-drags");
  for (let i = 0; i < benchDrags; i++) await dragEndHandle(page, "mouse", i % 2 ? -12 : 12, i % 4 < 2 ? 8 : -8);
  const ms = (await state(page)).flowMs;
  log(`flow regeneration in the page (wasm clock): n=${ms.length} p50 ${pct(ms, 50).toFixed(1)} ms, p90 ${pct(ms, 90).toFixed(1)} ms, min ${Math.min(...ms).toFixed(1)} ms`);
  await page.close();

  // 2. The renderer override.
  // The same page, its first download of the flow checkpoint failing as a dropped network would:
  // the app retries, loads the model and shows no error.
  const gl = await openPage("./?renderer=webgl", { failFirst: /\/models\// });
  await waitFor(gl.page, "the first frame with ?renderer=webgl", () => window.lilacTest && window.lilacTest.frames > 0);
  const backend = (await state(gl.page)).backend;
  log(`?renderer=webgl: backend ${backend}`);
  if (backend !== "Gl") fail(`?renderer=webgl gave the ${backend} backend`);
  if (gl.page.aborted.length) {
    await waitFor(gl.page, "the flow model after its failed first download", () => window.lilacTest.modelsLoadedMs !== null && window.lilacTest.flowRegenerations > 0);
    const s = await state(gl.page);
    log(`first model download failed (${gl.page.aborted[0].split("/").pop()}); downloaded on retry after ${(s.modelArrivedMs / 1000).toFixed(2)} s, loaded after ${(s.modelsLoadedMs / 1000).toFixed(2)} s`);
    if (s.errors.length) fail(`the app shows errors after the retried download: ${s.errors.join("; ")}`);
  } else log("this build embeds the flow checkpoint (nothing to download)");
  await gl.page.close();

  // 3. Kiosk mode, with short idle and cycle times.
  if (!flag("skip-kiosk")) {
    const { page: k } = await openPage("./?kiosk&idle_s=6&attract_cycle_s=6");
    await waitFor(k, "the kiosk's first screen", () => window.lilacTest && window.lilacTest.kiosk === "visitor" && window.lilacTest.endHandle && window.lilacTest.flowRegenerations > 0);
    await screenshotCheck(k, "kiosk-first-screen");
    await waitFor(k, "the attract loop (6 s idle)", () => window.lilacTest.kiosk === "attract", undefined, 30_000);
    // Halfway through a cycle the arrow holds the correction.
    await sleep(4000);
    const attract = await state(k);
    log(`attract loop: scene ${attract.scene}, ${attract.flowRegenerations} flow regenerations so far`);
    await screenshotCheck(k, "kiosk-attract-loop");
    // A tap wakes the booth (counted by the app, so a slow frame cannot hide it) on the first scene.
    const asleep = await state(k);
    await k.touchscreen.tap(640, 300);
    await waitFor(k, "a touch to wake the booth on the first scene", (n) => window.lilacTest.wakeUps > n && window.lilacTest.kiosk === "visitor" && window.lilacTest.scene === 0, asleep.wakeUps);
    // A finger resting on the screen longer than the idle time: the visitor is still there.
    await k.touchscreen.touchStart(640, 300);
    await sleep(9000);
    const holding = await state(k);
    await k.touchscreen.touchEnd();
    log(`a touch held 9 s (idle time 6 s): ${holding.kiosk}`);
    if (holding.kiosk !== "visitor") fail(`the attract loop started under a resting finger (${holding.kiosk})`);
    await sleep(300);
    await dragEndHandle(k, "touch", -50, 30);
    const left = Date.now();
    await screenshotCheck(k, "kiosk-after-touch-drag");
    // Nothing a visitor does may keep the booth from its attract loop: it comes back after the idle time.
    await waitFor(k, "the attract loop to come back after the visitor left", (n) => window.lilacTest.kiosk === "attract" && window.lilacTest.attractCycles > n, asleep.attractCycles, 60_000);
    log(`attract loop back ${((Date.now() - left) / 1000).toFixed(1)} s after the touch drag's flow came (idle time 6 s; the screenshot in between); ${(await state(k)).attractCycles} attract cycles in all`);
    await k.close();
  }

  if (problems.length) fail(`the browser reported:\n  ${problems.join("\n  ")}`);
  log(`PASS (web test ${((Date.now() - t0) / 1000).toFixed(1)} s)`);
}

main()
  .then(async () => {
    clearTimeout(watchdog);
    await browser?.close();
  })
  .catch(async (e) => {
    clearTimeout(watchdog);
    console.error(`FAIL: ${e instanceof TestFailure ? e.message : e.stack}`);
    if (problems.length && !(e.message || "").includes("the browser reported")) console.error(`the browser also reported:\n  ${problems.join("\n  ")}`);
    await browser?.close().catch(() => {});
    process.exit(1);
  });
