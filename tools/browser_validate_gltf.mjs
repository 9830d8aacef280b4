// Run the Khronos glTF-Validator (npm `gltf-validator`) on one or more .glb/.gltf files and
// print one JSON report per line: {"path", "numErrors", "numWarnings", "numInfos",
// "numHints", "messages": [...]}. Exit 0 even when a file has issues; the caller decides.
import { readFile } from "node:fs/promises";
import { createRequire } from "node:module";
import path from "node:path";

const require = createRequire(import.meta.url);
const validator = require("gltf-validator");

for (const file of process.argv.slice(2)) {
  const bytes = new Uint8Array(await readFile(file));
  const report = await validator.validateBytes(bytes, {
    uri: path.basename(file),
    maxIssues: 200,
    externalResourceFunction: (uri) =>
      readFile(path.resolve(path.dirname(file), decodeURIComponent(uri))).then(
        (b) => new Uint8Array(b),
      ),
  });
  const i = report.issues;
  console.log(
    JSON.stringify({
      path: file,
      numErrors: i.numErrors,
      numWarnings: i.numWarnings,
      numInfos: i.numInfos,
      numHints: i.numHints,
      messages: i.messages,
      info: report.info,
    }),
  );
}
