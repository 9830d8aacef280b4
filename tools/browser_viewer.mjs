// Drive the wakeup viewer in headless Chromium (playwright-core + Debian chromium) and save
// screenshots. Usage: node tools/browser_viewer.mjs URL OUTDIR [CHROMIUM]
// Prints one JSON line: {status, viewer: window.wakeupViewer, console: [...], shots: {...}}.
// Shots: photo.png (photo view with the background plate, after load), a.png and b.png
// (plate hidden, 1.0 s and 1.5 s after load: the test compares them), skeleton.png,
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
  await page.goto(url, { waitUntil: "load", timeout: 60000 });
  await page.waitForFunction(
    () => ["loaded", "error"].includes(document.body.dataset.status), null, { timeout: 60000 });
  result.status = await page.evaluate(() => document.body.dataset.status);
  const shot = async (name) => {
    const file = path.join(outDir, name);
    await page.screenshot({ path: file });
    result.shots[name.replace(".png", "")] = file;
  };
  if (result.status === "loaded") {
    const t0 = Date.now();
    await page.waitForTimeout(300);
    await shot("photo.png");
    if (await page.isEnabled("#plate")) await page.uncheck("#plate");
    await page.waitForTimeout(Math.max(0, 1000 - (Date.now() - t0)));
    await shot("a.png");
    await page.waitForTimeout(500);
    await shot("b.png");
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
