// Render a baked GLB with three.js's GLTFLoader in headless Chromium (SwiftShader WebGL).
// usage: node render.mjs FILE.glb OUT_DIR CAMERA_JSON
// CAMERA_JSON: {"position": [x, y, z], "target": [x, y, z], "up": [x, y, z],
//               "fov": degrees (vertical), "width": px, "height": px}  (glTF frame, y up)
// Writes OUT_DIR/engine.png (the file's materials, a hemisphere light), lit.png (white,
// the lightmap as aoMap: the occlusion itself, linear) and unlit.png (white, no aoMap);
// prints {"errors": [...], "meshes": n, "aoChannels": [...], "files": {...}} as JSON.
import { createServer } from "node:http";
import { readFile, writeFile, mkdir, mkdtemp, rm } from "node:fs/promises";
import { tmpdir } from "node:os";
import path from "node:path";
import { fileURLToPath } from "node:url";
import puppeteer from "puppeteer-core";

const [glb, outDir, cameraJson] = process.argv.slice(2);
const here = path.dirname(fileURLToPath(import.meta.url));
const three = path.join(here, "node_modules", "three");

// the page: three.js by an import map, the scene, three renders read back as PNG
const page = `<!doctype html><html><body style="margin:0">
<script type="importmap">{"imports": {"three": "/build/three.module.js",
                                     "three/addons/": "/addons/"}}</script>
<script type="module">
import * as THREE from "three";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
const camera_ = ${cameraJson};
try {
  const renderer = new THREE.WebGLRenderer({ antialias: false, preserveDrawingBuffer: true,
                                             alpha: true });
  renderer.setPixelRatio(1);
  renderer.setSize(camera_.width, camera_.height);
  renderer.setClearColor(0x000000, 0);
  document.body.appendChild(renderer.domElement);
  const gltf = await new GLTFLoader().loadAsync("/scene.glb");
  const camera = new THREE.PerspectiveCamera(camera_.fov, camera_.width / camera_.height,
                                             camera_.near, camera_.far);
  camera.position.fromArray(camera_.position);
  camera.up.fromArray(camera_.up);
  camera.lookAt(new THREE.Vector3().fromArray(camera_.target));
  const shots = {};
  const shoot = (name) => { renderer.render(gltf.scene, camera);
                            shots[name] = renderer.domElement.toDataURL("image/png"); };
  const light = new THREE.HemisphereLight(0xffffff, 0x404040, 3);
  gltf.scene.add(light);
  shoot("engine");
  gltf.scene.remove(light);
  renderer.outputColorSpace = THREE.LinearSRGBColorSpace;
  const meshes = [];
  gltf.scene.traverse((o) => { if (o.isMesh) meshes.push(o); });
  const aoChannels = meshes.map((o) => o.material.aoMap ? o.material.aoMap.channel : null);
  for (const o of meshes)
    o.material = new THREE.MeshBasicMaterial({ color: 0xffffff, aoMap: o.material.aoMap,
                                               side: THREE.DoubleSide });
  shoot("lit");
  for (const o of meshes) { o.material.aoMap = null; o.material.needsUpdate = true; }
  shoot("unlit");
  window.RESULT = { meshes: meshes.length, aoChannels, shots };
} catch (error) {
  window.RESULT = { error: String(error && error.stack || error) };
}
</script></body></html>`;

const files = {
  "/": ["text/html", Buffer.from(page)],
  "/scene.glb": ["model/gltf-binary", await readFile(glb)],
  "/favicon.ico": ["image/x-icon", Buffer.alloc(0)],
};
const server = createServer(async (request, response) => {
  const url = request.url.split("?")[0];
  let found = files[url];
  if (!found && (url.startsWith("/build/") || url.startsWith("/addons/"))) {
    const file = url.startsWith("/build/") ? path.join(three, url)
      : path.join(three, "examples", "jsm", url.slice("/addons/".length));
    if (file.startsWith(three)) {
      found = await readFile(file).then((b) => ["text/javascript", b], () => undefined);
    }
  }
  if (!found) { response.writeHead(404); response.end(); return; }
  response.writeHead(200, { "content-type": found[0] });
  response.end(found[1]);
});
await new Promise((resolve) => server.listen(0, "127.0.0.1", resolve));

const profile = await mkdtemp(path.join(tmpdir(), "baker-chromium-"));
const browser = await puppeteer.launch({
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  headless: true,
  args: ["--headless=new", "--no-sandbox", "--use-angle=swiftshader",
         "--enable-unsafe-swiftshader", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic",
         `--user-data-dir=${profile}`],
});
const errors = [];
let result;
try {
  const tab = await browser.newPage();
  tab.on("console", (message) => { if (message.type() === "error") errors.push(message.text()); });
  tab.on("pageerror", (error) => errors.push(String(error)));
  await tab.goto(`http://127.0.0.1:${server.address().port}/`);
  await tab.waitForFunction("window.RESULT !== undefined", { timeout: 120000 });
  result = await tab.evaluate("window.RESULT");
} finally {
  await browser.close();
  server.close();
  await rm(profile, { recursive: true, force: true });
}
if (result.error) errors.push(result.error);
await mkdir(outDir, { recursive: true });
const written = {};
for (const [name, url] of Object.entries(result.shots || {})) {
  written[name] = path.join(outDir, `${name}.png`);
  await writeFile(written[name], Buffer.from(url.split(",")[1], "base64"));
}
process.stdout.write(JSON.stringify({ errors, meshes: result.meshes,
                                      aoChannels: result.aoChannels, files: written }));
