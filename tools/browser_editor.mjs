// Drive the wakeup editor in headless Chromium (playwright-core + Debian chromium).
// Usage: node tools/browser_editor.mjs URL OUTDIR [CHROMIUM] [STROKE_JSON]
// Drags the left wrist keypoint 40 photo pixels right, erases a mask stroke (STROKE_JSON), fits the
// template, drags the left elbow joint of the rig (turning the upper arm), saves.
// Then, in the side view, drags the left hand (turning the forearm towards the camera).
// Shots: start.png, keypoints.png, labels.png, pose.png, side_before.png, side.png, saved.png.
// Prints one JSON line: {status, moved: {from, to}, joint, console: [...], shots: {...}}.
import { chromium } from "playwright-core";
import { mkdirSync, mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import path from "node:path";

const [url, outDir, executablePath = "/usr/bin/chromium", strokeJson] = process.argv.slice(2);
// the mask erase stroke, two photo points: [[x0, y0], [x1, y1]]
const s0 = { stroke: JSON.parse(strokeJson || "[[300, 420], [340, 440]]") };
mkdirSync(outDir, { recursive: true });
const profile = mkdtempSync(path.join(tmpdir(), "wakeup-chromium-"));
const args = [
  "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
  "--disable-background-networking", "--disable-component-update", "--disable-sync",
];
const result = { status: "not-started", console: [], shots: {} };
let context;
try {
  context = await chromium.launchPersistentContext(profile, {
    executablePath, args, headless: true, timeout: 60000, viewport: { width: 1000, height: 800 },
  });
  const page = await context.newPage();
  page.on("console", (m) => result.console.push(`${m.type()}: ${m.text()}`));
  page.on("pageerror", (e) => result.console.push(`pageerror: ${e.message}`));
  await page.goto(url, { waitUntil: "load", timeout: 60000 });
  await page.waitForFunction(
    () => ["ready", "error"].includes(document.body.dataset.status), null, { timeout: 60000 });
  result.status = await page.evaluate(() => document.body.dataset.status);
  const shot = async (name) => {
    const file = path.join(outDir, name);
    await page.screenshot({ path: file });
    result.shots[name.replace(".png", "")] = file;
  };
  // photo pixel -> page pixel
  const toPage = (xy) => page.evaluate(([x, y]) => {
    const r = document.getElementById("canvas").getBoundingClientRect();
    const k = window.wakeupEditor.scale;
    return [r.left + x * k, r.top + y * k];
  }, xy);
  const dragPage = async (from, to) => {
    await page.mouse.move(...from);
    await page.mouse.down();
    await page.mouse.move(...to, { steps: 6 });
    await page.mouse.up();
  };
  if (result.status === "ready") {
    await shot("start.png");
    const wrist = await page.evaluate(() => {
      const s = window.wakeupEditor.state;
      return s.keypoints[s.keypoint_names.indexOf("left_wrist")];
    });
    const to = [wrist[0] + 40, wrist[1]];
    const saved = page.waitForResponse((r) => r.url().endsWith("/api/keypoints"));
    await dragPage(await toPage(wrist), await toPage(to));
    await saved;
    result.moved = { from: wrist, to };
    // an erase stroke across the left thigh (photo pixels, the caller checks the saved mask)
    await page.check("input[name=tool][value=mask]");
    await page.check("input[name=mode][value=erase]");
    const painted = page.waitForResponse((r) => r.url().endsWith("/api/paint"));
    const [x0, y0] = [s0.stroke[0][0], s0.stroke[0][1]];
    const [x1, y1] = [s0.stroke[1][0], s0.stroke[1][1]];
    await dragPage(await toPage([x0, y0]), await toPage([x1, y1]));
    await painted;
    await page.waitForTimeout(200);
    await shot("keypoints.png");
    await page.click("#fit");
    await page.waitForFunction(
      () => document.getElementById("status").textContent.startsWith("fitted"), null,
      { timeout: 120000 });
    await page.check("input[name=tool][value=labels]");
    await page.waitForTimeout(300);
    await shot("labels.png");
    await page.check("input[name=tool][value=pose]");
    const elbow = await page.evaluate(() => {
      const sk = window.wakeupEditor.state.skeleton;
      return sk.xy[sk.names.indexOf("lowerarm_l")];
    });
    const target = [elbow[0] + 50, elbow[1] - 70];
    const posedDrag = async (from, to) => {
      const version = await page.evaluate(() => window.wakeupEditor.poseVersion);
      await dragPage(from, to);
      // the mesh pictures of the new pose have loaded
      await page.waitForFunction((v) => window.wakeupEditor.poseVersion > v, version,
        { timeout: 60000 });
      await page.waitForTimeout(100);
    };
    await posedDrag(await toPage(elbow), await toPage(target));
    result.joint = {
      from: elbow, target,
      to: await page.evaluate(() => {
        const sk = window.wakeupEditor.state.skeleton;
        return { xy: sk.xy[sk.names.indexOf("lowerarm_l")], edited: sk.edited };
      }),
    };
    await shot("pose.png");
    // the side view: swing the left forearm towards the photo's camera
    await page.check("#side");
    await page.waitForTimeout(300);
    await shot("side_before.png");
    const hand = await page.evaluate(() => {
      const sk = window.wakeupEditor.state.skeleton;
      return [sk.side_xy[sk.names.indexOf("lowerarm_l")], sk.side_xy[sk.names.indexOf("hand_l")]];
    });
    const sideTarget = [hand[0][0] - 60, hand[0][1] + 20];  // the person faces screen-left
    await posedDrag(await toPage(hand[1]), await toPage(sideTarget));
    result.side = { from: hand[1], target: sideTarget, edited: await page.evaluate(
      () => window.wakeupEditor.state.skeleton.edited) };
    await shot("side.png");
    await page.uncheck("#side");
    await page.click("#save");
    await page.waitForFunction(() => document.getElementById("status").textContent.startsWith("saved"));
    result.saved = await page.evaluate(() => window.wakeupEditor.state.saved);
    result.command = await page.inputValue("#command");
    await shot("saved.png");
  }
  result.statusText = await page.evaluate(() => document.getElementById("status").textContent);
} catch (err) {
  result.status = "error";
  result.error = String(err && err.stack || err);
} finally {
  if (context) await context.close();
  rmSync(profile, { recursive: true, force: true });
}
console.log(JSON.stringify(result));
