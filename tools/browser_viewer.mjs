// Drive the wakeup viewer in headless Chromium (playwright-core + Debian chromium) and save
// screenshots. Usage: node tools/browser_viewer.mjs URL OUTDIR [CHROMIUM]
// Prints one JSON line: {status, viewer: window.wakeupViewer, console: [...], shots: {...}}.
// Shots: photo.png (photo view with the background plate) and a.png (plate hidden), both
// paused at exactly 1.0 s of animation, b.png paused at 1.3 s; `times` has the animation
// time, clip time, clip and frames drawn of every shot), skeleton.png,
// orbit.png (after a mouse drag: the character stepping out of the picture).
import { chromium } from "playwright-core";
import { mkdirSync, mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import path from "node:path";

const [url, outDir, executablePath = "/usr/bin/chromium"] = process.argv.slice(2);
mkdirSync(outDir, { recursive: true });
const profile = mkdtempSync(path.join(tmpdir(), "wakeup-chromium-"));
const args = [
  "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
  "--disable-background-networking", "--disable-component-update", "--disable-sync",
  "--enable-unsafe-swiftshader",
];
const result = { status: "not-started", console: [], shots: {} };
let context;
try {
  // a fresh profile every run (playwright passes it as --user-data-dir)
  context = await chromium.launchPersistentContext(profile, {
    executablePath, args, headless: true, timeout: 60000, viewport: { width: 640, height: 720 },
  });
  const page = await context.newPage();
  page.on("console", (m) => result.console.push(`${m.type()}: ${m.text()}`));
  page.on("pageerror", (e) => result.console.push(`pageerror: ${e.message}`));
  // pure magenta behind the character, so the caller can segment it by colour
  await page.goto(`${url}?pause=1.0&clear=ff00ff`, { waitUntil: "load", timeout: 60000 });
  await page.waitForFunction(
    () => ["loaded", "error"].includes(document.body.dataset.status), null, { timeout: 60000 });
  result.status = await page.evaluate(() => document.body.dataset.status);
  const shot = async (name) => {
    const file = path.join(outDir, name);
    await page.screenshot({ path: file });
    const key = name.replace(".png", "");
    result.shots[key] = file;
    result.times = result.times || {};
    result.times[key] = await page.evaluate(() => {
      const v = window.wakeupViewer;
      return { time: v.time, clipTime: v.clipTime, clip: v.clip, frames: v.frames };
    });
  };
  if (result.status === "loaded") {
    // The page pauses itself at exactly 1.0 s of animation (?pause=1.0); later shots pause
    // at known times too, so the caller can check the pose it sees.
    const pausedShot = async (name, t) => {
      const frames = await page.evaluate((t) => {
        const v = window.wakeupViewer;
        if (t !== null) Object.assign(v, { pauseAt: t, paused: false });
        return v.frames;
      }, t);
      await page.waitForFunction(
        (n) => window.wakeupViewer.paused && window.wakeupViewer.frames > n + 2, frames,
        { timeout: 60000 });
      await shot(name);
    };
    await pausedShot("photo.png", null);
    if (await page.isEnabled("#plate")) await page.uncheck("#plate");
    await pausedShot("a.png", null);
    await pausedShot("b.png", 1.3);
    await page.evaluate(() => { window.wakeupViewer.paused = false; });
    await page.check("#playing");
    await page.check("#skeleton");
    await page.waitForTimeout(100);
    await shot("skeleton.png");
    await page.uncheck("#skeleton");
    if (await page.isEnabled("#plate")) await page.check("#plate");
    await page.mouse.move(320, 400);
    await page.mouse.down();
    await page.mouse.move(470, 380, { steps: 8 });
    await page.mouse.up();
    await page.waitForTimeout(400);
    await shot("orbit.png");
  }
  result.viewer = await page.evaluate(() => {
    const { play, centre, ...rest } = window.wakeupViewer || {};
    return rest;
  });
} catch (err) {
  result.status = "failed";
  result.error = String(err && err.stack ? err.stack : err);
} finally {
  if (context) await context.close();
  rmSync(profile, { recursive: true, force: true });
}
console.log(JSON.stringify(result));
