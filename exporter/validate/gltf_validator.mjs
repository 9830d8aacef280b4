// Run the Khronos glTF-Validator (npm "gltf-validator") on one file; print its JSON report.
// Usage: node gltf_validator.mjs <node_modules dir> <asset path> [maxIssues] [allowExternal 0|1]
// External resources (.bin, images) are read only from the asset's own folder unless allowed.
import { createRequire } from "node:module";
import fs from "node:fs";
import path from "node:path";

const [nodeModules, asset, maxIssues = "0", allowExternal = "0"] = process.argv.slice(2);
const require = createRequire(path.join(nodeModules, "noop.js"));
const validator = require("gltf-validator");

const folder = path.dirname(fs.realpathSync(asset));
const inside = (p) => {
  const rel = path.relative(folder, p);
  return rel && !rel.startsWith("..") && !path.isAbsolute(rel);
};

const data = new Uint8Array(fs.readFileSync(asset));
validator
  .validateBytes(data, {
    uri: path.basename(asset),
    maxIssues: Number(maxIssues),
    externalResourceFunction: (uri) =>
      new Promise((resolve, reject) => {
        if (/^[a-z][a-z0-9+.-]*:/i.test(uri) || path.isAbsolute(uri)) {
          reject(`refusing to read ${uri}: not a relative path inside the asset folder`);
          return;
        }
        const target = path.resolve(folder, decodeURIComponent(uri));
        let real = target;
        try { real = fs.realpathSync(target); } catch (e) { reject(`cannot read ${uri}`); return; }
        if (allowExternal !== "1" && !inside(real)) {
          reject(`refusing to read ${uri}: outside the asset folder`);
          return;
        }
        fs.readFile(real, (err, buf) => (err ? reject(`cannot read ${uri}`) : resolve(new Uint8Array(buf))));
      }),
  })
  .then((report) => process.stdout.write(JSON.stringify(report)))
  .catch((error) => {
    process.stdout.write(JSON.stringify({ fatal: String(error) }));
    process.exitCode = 3;
  });
