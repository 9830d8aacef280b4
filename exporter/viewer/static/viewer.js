// wakeup viewer: loads asset.glb with three.js, plays its clips, orbits, shows the skeleton,
// and puts the photo's background plate behind the character as seen from the photo camera
// (the camera node whose extras carry "wakeup:photoCamera"), so the character can walk out
// of the picture. Reports its state on document.body.dataset and window.wakeupViewer.
import * as THREE from "three";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";

const PHOTO_KEY = "wakeup:photoCamera";
const $ = (id) => document.getElementById(id);
const report = (window.wakeupViewer = { status: "loading", frames: 0 });
Object.defineProperty(report, "time", { enumerable: true, get: () => (mixer ? mixer.time : 0) });
Object.defineProperty(report, "clipTime", { enumerable: true, get: () => (current ? current.time : 0) });

function setStatus(status, text) {
  report.status = status;
  document.body.dataset.status = status;
  $("status").textContent = text;
  $("status").className = status === "error" ? "error" : "";
}

const container = $("view");
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio);
const params = new URLSearchParams(location.search);
// ?clear=RRGGBB sets the background colour (tests use a colour no character has)
renderer.setClearColor(/^[0-9a-f]{6}$/i.test(params.get("clear") || "") ? `#${params.get("clear")}` : 0x1d2127, 1);
container.appendChild(renderer.domElement);

const scene = new THREE.Scene();
scene.add(new THREE.HemisphereLight(0xffffff, 0x445060, 1.6));
const sun = new THREE.DirectionalLight(0xffffff, 2.2);
sun.position.set(1.5, 3.0, 2.5);
scene.add(sun);

const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 200);
const controls = new OrbitControls(camera, renderer.domElement);
controls.enableDamping = true;
const timer = new THREE.Timer();

let mixer = null;
let actions = new Map();
let current = null;
let photo = null; // {node, width, height, focalPx, principal}
let photoMode = false;
let plate = null;
let skeletonHelper = null;

function photoProjection(width, height) {
  // Fit the photo inside the viewport (letterbox) and build the projection from its
  // pinhole intrinsics, so the plate and the character line up as in the photo.
  const s = Math.min(width / photo.width, height / photo.height);
  const f = photo.focalPx * s;
  const cx = (width - photo.width * s) / 2 + photo.principal[0] * s;
  const cy = (height - photo.height * s) / 2 + photo.principal[1] * s;
  const n = camera.near, far = camera.far;
  const m = new THREE.Matrix4();
  m.set(
    (2 * f) / width, 0, 1 - (2 * cx) / width, 0,
    0, (2 * f) / height, (2 * cy) / height - 1, 0,
    0, 0, -(far + n) / (far - n), (-2 * far * n) / (far - n),
    0, 0, -1, 0,
  );
  return m;
}

function resize() {
  const w = container.clientWidth, h = container.clientHeight;
  renderer.setSize(w, h, false);
  renderer.domElement.style.width = "100%";
  renderer.domElement.style.height = "100%";
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
  if (photoMode && photo) {
    camera.projectionMatrix.copy(photoProjection(w, h));
    camera.projectionMatrixInverse.copy(camera.projectionMatrix).invert();
  }
}

function enterPhotoView() {
  if (!photo) return;
  photo.node.updateWorldMatrix(true, false);
  photo.node.matrixWorld.decompose(camera.position, camera.quaternion, new THREE.Vector3());
  camera.fov = THREE.MathUtils.radToDeg(2 * Math.atan(photo.height / 2 / photo.focalPx));
  // orbit about the point of the character nearest the optical axis
  const forward = new THREE.Vector3(0, 0, -1).applyQuaternion(camera.quaternion);
  const toCentre = report.centre.clone().sub(camera.position);
  controls.target.copy(camera.position).addScaledVector(forward, toCentre.dot(forward));
  photoMode = true;
  report.view = "photo";
  resize();
}

function leavePhotoView() {
  if (!photoMode) return;
  photoMode = false;
  report.view = "orbit";
  resize();
}

function makePlate(texture, depth) {
  // The photo as a quad at `depth` in front of the photo camera, exactly filling its view.
  const { width: W, height: H, focalPx: f, principal: [cx, cy] } = photo;
  const corner = (u, v) => [((u - cx) / f) * depth, (-(v - cy) / f) * depth, -depth];
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute(
    "position",
    new THREE.Float32BufferAttribute([...corner(0, H), ...corner(W, H), ...corner(W, 0), ...corner(0, 0)], 3),
  );
  geometry.setAttribute("uv", new THREE.Float32BufferAttribute([0, 0, 1, 0, 1, 1, 0, 1], 2));
  geometry.setIndex([0, 1, 2, 0, 2, 3]);
  texture.colorSpace = THREE.SRGBColorSpace;
  const material = new THREE.MeshBasicMaterial({ map: texture, toneMapped: false, side: THREE.DoubleSide });
  const mesh = new THREE.Mesh(geometry, material);
  mesh.name = "BackgroundPlate";
  mesh.renderOrder = -1;
  photo.node.add(mesh); // lives in the photo camera's frame
  return mesh;
}

function play(name) {
  const next = actions.get(name);
  if (!next) return false;
  if (current && current !== next) current.stop();
  next.reset().play();
  mixer.setTime(0); // `time` counts seconds since this clip started
  current = next;
  report.clip = name;
  $("clip").value = name;
  return true;
}
report.play = play;

async function main() {
  const info = await (await fetch("info.json")).json();
  $("title").textContent = info.name;
  document.title = `wakeup · ${info.name}`;
  const gltf = await new GLTFLoader().loadAsync("asset.glb");
  const root = gltf.scene;
  scene.add(root);
  root.updateMatrixWorld(true);

  const skinned = [];
  root.traverse((o) => {
    if (o.isSkinnedMesh) skinned.push(o);
    if (o.isCamera && o.userData[PHOTO_KEY]) photo = { node: o, ...o.userData[PHOTO_KEY] };
  });
  const bones = new Set();
  for (const m of skinned) for (const b of m.skeleton.bones) bones.add(b);

  const box = new THREE.Box3();
  for (const m of skinned) {
    m.computeBoundingBox();
    box.union(m.boundingBox.clone().applyMatrix4(m.matrixWorld));
  }
  if (box.isEmpty()) box.setFromObject(root); // a glb without a skinned mesh
  if (box.isEmpty()) box.set(new THREE.Vector3(-1, 0, -1), new THREE.Vector3(1, 2, 1));
  report.centre = box.getCenter(new THREE.Vector3());
  const size = box.getSize(new THREE.Vector3()).length();

  mixer = new THREE.AnimationMixer(root);
  actions = new Map(gltf.animations.map((clip) => [clip.name, mixer.clipAction(clip)]));
  const select = $("clip");
  for (const clip of gltf.animations) select.add(new Option(`${clip.name} (${clip.duration.toFixed(2)} s)`, clip.name));
  select.addEventListener("change", () => play(select.value));
  $("playing").addEventListener("change", (e) => (report.paused = !e.target.checked));

  skeletonHelper = new THREE.SkeletonHelper(root);
  skeletonHelper.visible = false;
  skeletonHelper.material.depthTest = false;
  scene.add(skeletonHelper);
  $("skeleton").addEventListener("change", (e) => (skeletonHelper.visible = e.target.checked));

  camera.position.copy(report.centre).add(new THREE.Vector3(0.6, 0.2, 1.6).multiplyScalar(size));
  controls.target.copy(report.centre);
  camera.near = Math.max(size / 500, 0.005);
  camera.far = size * 100;
  controls.addEventListener("start", leavePhotoView);
  $("photo-view").addEventListener("click", enterPhotoView);

  if (photo && info.background) {
    const texture = await new THREE.TextureLoader().loadAsync("background.png");
    // behind the character: past its farthest point as the photo camera sees it
    const inv = photo.node.matrixWorld.clone().invert();
    const corners = [];
    for (const x of [box.min.x, box.max.x]) for (const y of [box.min.y, box.max.y]) for (const z of [box.min.z, box.max.z])
      corners.push(-new THREE.Vector3(x, y, z).applyMatrix4(inv).z);
    plate = makePlate(texture, Math.max(...corners) + 0.25 * size);
    $("plate").addEventListener("change", (e) => (plate.visible = e.target.checked));
  } else {
    $("plate").checked = false;
    $("plate").disabled = true;
  }
  $("photo-view").disabled = !photo;
  if (photo) enterPhotoView();
  resize();

  const wanted = params.get("clip");
  if (params.has("pause")) report.pauseAt = Number(params.get("pause"));
  if (gltf.animations.length) play(wanted && actions.has(wanted) ? wanted : gltf.animations[0].name);

  Object.assign(report, {
    name: info.name,
    bones: bones.size,
    clips: gltf.animations.length,
    clipNames: gltf.animations.map((c) => c.name),
    skinnedMeshes: skinned.length,
    photoCamera: Boolean(photo),
    background: Boolean(plate),
  });
  document.body.dataset.bones = String(bones.size);
  document.body.dataset.clips = String(gltf.animations.length);
  setStatus("loaded", `${bones.size} bones · ${gltf.animations.length} clips`);
  console.log(`wakeup-viewer: loaded bones=${bones.size} clips=${gltf.animations.length}`);
}

function frame(time) {
  timer.update(time);
  const dt = timer.getDelta();
  if (mixer && !report.paused) {
    // `pauseAt` (set by tests and scripts) stops the animation exactly at that mixer time
    let step = dt;
    if (report.pauseAt != null && mixer.time + step >= report.pauseAt) {
      step = Math.max(0, report.pauseAt - mixer.time);
      report.pauseAt = null;
      report.paused = true;
      $("playing").checked = false;
    }
    mixer.update(step);
  }
  if (!photoMode) controls.update(); // in photo view the camera keeps the photo's exact pose
  else {
    camera.projectionMatrix.copy(photoProjection(container.clientWidth, container.clientHeight));
    camera.projectionMatrixInverse.copy(camera.projectionMatrix).invert();
  }
  renderer.render(scene, camera);
  report.frames += 1;
  requestAnimationFrame(frame);
}

window.addEventListener("resize", resize);
resize();
requestAnimationFrame(frame);
main().catch((err) => {
  setStatus("error", `could not load the asset: ${err.message || err}`);
  document.body.dataset.error = String(err.message || err);
  console.error("wakeup-viewer: error", err);
});
