// Time to the first frame of the web build in headless Chromium (run by scripts/bench-web.sh):
// opens the page --loads times, each in a fresh browser context (no HTTP or code cache), and prints
// per load the time from navigation start to the app's first published frame and to its first
// flow prediction (the app's own stamps, window.lilacTest.firstFrameMs and firstFlowMs), when the
// wasm and a separately fetched checkpoint had arrived, then the median, min and max of each; and
// the frame time while the pointer moves over the page.
//
// --mbps M throttles the page's network to M megabits per second down (and 20 ms latency), as on
// a booth's Wi-Fi; the local server alone is far faster than any real network.
//
// Usage: node first-frame.mjs --url http://127.0.0.1:PORT/ [--chromium PATH] [--loads N] [--query Q] [--seen] [--mbps M]
import puppeteer from "puppeteer-core";
import { CHROMIUM_ARGS, chromiumPath, flag, opt } from "./cli.mjs";

const url = opt("url");
const chromium = chromiumPath();
const loads = Number(opt("loads", "5"));
const query = opt("query", "");
// --seen: the times as the rAF loop saw them even where the app stamps its own (to compare with
// builds that do not).
const seenOnly = flag("seen");
const mbps = opt("mbps") === undefined ? null : Number(opt("mbps"));
if (!url) {
  console.error("usage: node first-frame.mjs --url http://127.0.0.1:PORT/ [--loads N]");
  process.exit(2);
}

const browser = await puppeteer.launch({
  executablePath: chromium,
  headless: true,
  args: CHROMIUM_ARGS,
});
const firstFrame = [];
const firstFlow = [];
const frameMs = [];
try {
  for (let i = 0; i < loads; i++) {
    const context = await browser.createBrowserContext();
    const page = await context.newPage();
    await page.setViewport({ width: 1280, height: 800 });
    if (mbps !== null) {
      await page.emulateNetworkConditions({ download: (mbps * 1e6) / 8, upload: (mbps * 1e6) / 8, latency: 20 });
    }
    // Builds without their own stamps: seen from a requestAnimationFrame loop (which a slow frame
    // right after the first can delay).
    await page.evaluateOnNewDocument(() => {
      const poll = () => {
        const t = window.lilacTest;
        if (t && t.frames > 0 && window.seenFirstFrameMs === undefined) window.seenFirstFrameMs = performance.now();
        if (t && t.flowRegenerations > 0) window.seenFirstFlowMs = performance.now();
        else requestAnimationFrame(poll);
      };
      requestAnimationFrame(poll);
    });
    await page.goto(new URL(query, url).href, { waitUntil: "load", timeout: 60_000 });
    // The app stamps both times itself (performance.now() when the frame was published).
    await page.waitForFunction(() => window.lilacTest && (window.lilacTest.firstFlowMs ?? window.seenFirstFlowMs ?? null) !== null, { timeout: 120_000, polling: 50 });
    await page.waitForFunction((seen) => !seen || window.seenFirstFlowMs !== undefined, { timeout: 120_000, polling: 50 }, seenOnly);
    const t = await page.evaluate((seen) => (seen
      ? [window.seenFirstFrameMs, window.seenFirstFlowMs]
      : [window.lilacTest.firstFrameMs ?? window.seenFirstFrameMs, window.lilacTest.firstFlowMs ?? window.seenFirstFlowMs]), seenOnly);
    firstFrame.push(t[0] / 1000);
    firstFlow.push(t[1] / 1000);
    // When the wasm and a separately fetched checkpoint (models/...) had arrived.
    const arrived = await page.evaluate(() => performance.getEntriesByType("resource")
      .filter((e) => /\.wasm$|\/models\//.test(e.name))
      .map((e) => `${e.name.split("/").pop()} ${(e.responseEnd / 1000).toFixed(2)} s`)
      .concat([["in the app", window.lilacTest.modelArrivedMs], ["models loaded", window.lilacTest.modelsLoadedMs]]
        .filter(([, v]) => typeof v === "number").map(([k, v]) => `${k} ${(v / 1000).toFixed(2)} s`)));
    // Then the frame time while the pointer moves over the 3D view (each move asks for a frame).
    await page.waitForFunction(() => !window.lilacTest.flowBusy, { timeout: 60_000, polling: 50 });
    const f0 = await page.evaluate(() => window.lilacTest.frames);
    const m0 = Date.now();
    for (let k = 0; k < 8; k++) {
      await page.mouse.move(700 + (k % 2) * 3, 500);
      await new Promise((r) => setTimeout(r, 100));
    }
    const frames = (await page.evaluate(() => window.lilacTest.frames)) - f0;
    frameMs.push((Date.now() - m0) / Math.max(frames, 1));
    console.log(`load ${i + 1}: first frame ${firstFrame.at(-1).toFixed(2)} s, first flow ${firstFlow.at(-1).toFixed(2)} s, then ${frameMs.at(-1).toFixed(0)} ms a frame (${frames} frames while the pointer moved); arrived: ${arrived.join(", ")}`);
    await context.close();
  }
} finally {
  await browser.close();
}
const summary = (xs) => {
  const s = [...xs].sort((a, b) => a - b);
  return `median ${s[Math.floor(s.length / 2)].toFixed(2)} s, min ${s[0].toFixed(2)} s, max ${s.at(-1).toFixed(2)} s`;
};
console.log(`first frame over ${loads} loads: ${summary(firstFrame)}`);
console.log(`first flow over ${loads} loads: ${summary(firstFlow)}`);
console.log(`frame time over ${loads} loads: ${summary(frameMs.map((x) => x / 1000))}`);
