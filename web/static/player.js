// The 3D player: a BVH from the archive (three.js's BVHLoader), drawn as the terminal
// renderer draws it (engine/render/spec.py's Style, from /api/style.json): capsule bones and
// joint spheres, a ground grid that follows the avatar, a flat shadow along the light, and a
// ring where a point touches the floor. Play/pause (space), scrub, speed, orbit.
import * as THREE from "three";
import { BVHLoader } from "three/addons/loaders/BVHLoader.js";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";

const HUMAN_SIZE_METRES = 2.0; // engine/render/frames.py: a human rest pose's bounding-box diagonal
const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(location.search);
const src = params.get("src") || "";
const title = params.get("title") || src.split("/").pop();

function fail(text) {
  const m = $("message");
  m.textContent = text;
  m.hidden = false;
  document.body.dataset.state = "error";
}

function colour(rgb) {
  return new THREE.Color().setRGB(rgb[0] / 255, rgb[1] / 255, rgb[2] / 255, THREE.SRGBColorSpace);
}

function flatShadowMatrix(light, floor) {
  // every point moves along the light onto the plane y = floor (engine/render/scene.py)
  const [lx, ly, lz] = light;
  const a = lx / ly, c = lz / ly;
  return new THREE.Matrix4().set(1, -a, 0, a * floor, 0, 0, 0, floor + 0.002, 0, -c, 1, c * floor, 0, 0, 0, 1);
}

async function main() {
  $("title").textContent = title;
  document.title = "avatar player: " + title;
  if (!src.startsWith("/files/")) {
    fail("Nothing to play: open a clip from the archive page.");
    return;
  }
  $("download").href = src;
  const style = await (await fetch("/api/style.json")).json();
  let result;
  try {
    result = await new BVHLoader().loadAsync(src);
  } catch (err) {
    fail("Cannot read this motion: " + err.message);
    return;
  }
  const { skeleton, clip } = result;
  const bones = skeleton.bones;
  const parents = bones.map((b) => bones.indexOf(b.parent));

  const view = $("view");
  const renderer = new THREE.WebGLRenderer({ antialias: true });
  renderer.setPixelRatio(window.devicePixelRatio);
  view.append(renderer.domElement);
  const scene = new THREE.Scene();
  scene.background = colour(style.background);
  const camera = new THREE.PerspectiveCamera(40, 1, 0.05, 200);
  const controls = new OrbitControls(camera, renderer.domElement);
  controls.enableDamping = true;

  const light = new THREE.DirectionalLight(0xffffff, 2.2);
  const [lx, ly, lz] = style.light_direction;
  light.position.set(-lx, -ly, -lz);
  scene.add(light, new THREE.AmbientLight(0xffffff, 0.9));

  // the figure: BVH units scaled to metres as the terminal renderer guesses them
  const figure = new THREE.Group();
  figure.add(bones[0]);
  scene.add(figure);
  figure.updateMatrixWorld(true);
  const box = new THREE.Box3();
  const p = new THREE.Vector3();
  for (const b of bones) box.expandByPoint(b.getWorldPosition(p));
  const size = box.getSize(new THREE.Vector3()).length();
  figure.scale.setScalar(HUMAN_SIZE_METRES / Math.max(size, 1e-9));

  const mixer = new THREE.AnimationMixer(bones[0]);
  const action = mixer.clipAction(clip);
  action.play();
  const duration = Math.max(clip.duration, 1e-6);
  const frames = clip.tracks.length ? clip.tracks[0].times.length : 1;

  const points = bones.map(() => new THREE.Vector3());
  function pose(t) {
    action.time = t;
    mixer.update(0);
    figure.updateMatrixWorld(true);
    bones.forEach((b, i) => b.getWorldPosition(points[i]));
  }

  // the ground: the 10th percentile of each frame's lowest point (a planted foot)
  const lows = [];
  for (let k = 0; k < 60; k++) {
    pose((duration * k) / 60);
    lows.push(Math.min(...points.map((q) => q.y)));
  }
  lows.sort((a, b) => a - b);
  const floor = lows[Math.floor(lows.length * 0.1)];

  const boneGeometry = new THREE.CylinderGeometry(style.bone_radius, style.bone_radius, 1, 14, 1, false);
  const capGeometry = new THREE.SphereGeometry(style.bone_radius, 14, 8);
  const jointGeometry = new THREE.SphereGeometry(style.joint_radius, 20, 12);
  const boneMaterial = new THREE.MeshLambertMaterial({ color: colour(style.bone) });
  const jointMaterial = new THREE.MeshLambertMaterial({ color: colour(style.joint) });
  const shadowMaterial = new THREE.MeshBasicMaterial({ color: colour(style.shadow) });

  const avatar = new THREE.Group();
  const shadow = new THREE.Group();
  shadow.matrixAutoUpdate = false;
  shadow.matrix.copy(flatShadowMatrix(style.light_direction, floor));
  if (style.show_shadow) scene.add(shadow);
  scene.add(avatar);

  const links = [];
  parents.forEach((parent, child) => {
    if (parent < 0) return;
    const mesh = new THREE.Mesh(boneGeometry, boneMaterial);
    const cap = new THREE.Mesh(capGeometry, boneMaterial);
    const flat = new THREE.Mesh(boneGeometry, shadowMaterial);
    avatar.add(mesh, cap);
    shadow.add(flat);
    links.push({ parent, child, mesh, cap, flat });
  });
  const joints = bones.map((b) => {
    const ball = new THREE.Mesh(b.type === "ENDSITE" ? capGeometry : jointGeometry, jointMaterial);
    const flat = new THREE.Mesh(ball.geometry, shadowMaterial);
    avatar.add(ball);
    shadow.add(flat);
    return { ball, flat };
  });

  const contactMaterial = new THREE.MeshBasicMaterial({ color: colour(style.contact), side: THREE.DoubleSide });
  const ringGeometry = new THREE.RingGeometry(style.contact_radius * 0.7, style.contact_radius, 32).rotateX(-Math.PI / 2);
  const rings = bones.map(() => {
    const ring = new THREE.Mesh(ringGeometry, contactMaterial);
    ring.visible = false;
    if (style.show_contacts) scene.add(ring);
    return ring;
  });

  const cells = Math.round((2 * style.grid_extent) / style.grid_spacing);
  const grid = new THREE.GridHelper(2 * style.grid_extent, cells, colour(style.grid), colour(style.grid));
  grid.position.y = floor;
  if (style.show_grid) scene.add(grid);

  const up = new THREE.Vector3(0, 1, 0);
  const dir = new THREE.Vector3();
  function place() {
    for (const { parent, child, mesh, cap, flat } of links) {
      const a = points[parent], b = points[child];
      dir.subVectors(b, a);
      const length = dir.length();
      for (const m of [mesh, flat]) {
        m.position.addVectors(a, b).multiplyScalar(0.5);
        m.scale.set(1, Math.max(length, 1e-6), 1);
        if (length > 1e-9) m.quaternion.setFromUnitVectors(up, dir.clone().divideScalar(length));
      }
      cap.position.copy(b);
    }
    joints.forEach(({ ball, flat }, i) => {
      ball.position.copy(points[i]);
      flat.position.copy(points[i]);
    });
    rings.forEach((ring, i) => {
      const q = points[i];
      ring.visible = q.y - floor < style.contact_height;
      ring.position.set(q.x, floor + 0.004, q.z);
    });
    const step = style.grid_spacing;
    grid.position.x = Math.round(points[0].x / step) * step;
    grid.position.z = Math.round(points[0].z / step) * step;
  }

  // the camera: in front of the figure, and following its root as it moves
  pose(0);
  const centre = new THREE.Vector3(points[0].x, floor + 0.9, points[0].z);
  camera.position.set(centre.x + 2.2, centre.y + 0.9, centre.z + 4.2);
  controls.target.copy(centre);
  controls.update();
  const followed = centre.clone();

  function resize() {
    const w = view.clientWidth, h = Math.max(view.clientHeight, 1);
    renderer.setSize(w, h);
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
  }
  window.addEventListener("resize", resize);
  resize();

  let playing = true, speed = 1, t = 0, scrubbing = false;
  const playButton = $("play"), scrub = $("scrub"), timeText = $("time");
  function setPlaying(on) {
    playing = on;
    playButton.textContent = on ? "pause" : "play";
    document.body.dataset.state = on ? "playing" : "paused";
  }
  playButton.addEventListener("click", () => setPlaying(!playing));
  window.addEventListener("keydown", (e) => {
    if (e.code === "Space" && e.target.tagName !== "SELECT") {
      e.preventDefault();
      setPlaying(!playing);
    }
  });
  $("speed").addEventListener("input", (e) => (speed = Number(e.target.value)));
  scrub.addEventListener("pointerdown", () => (scrubbing = true));
  scrub.addEventListener("pointerup", () => (scrubbing = false));
  scrub.addEventListener("input", () => {
    t = (Number(scrub.value) / 1000) * duration;
  });
  document.body.dataset.duration = duration.toFixed(3);
  $("info").textContent = `${frames} frames · ${duration.toFixed(2)} s · ${bones.length} points`;

  // idle means idle: a frame is drawn only while playing, orbiting or scrubbing
  let dirty = true;
  controls.addEventListener("change", () => (dirty = true));
  window.addEventListener("resize", () => (dirty = true));
  scrub.addEventListener("input", () => (dirty = true));
  const clock = new THREE.Clock();
  function frame() {
    const dt = Math.min(clock.getDelta(), 0.25);
    if (playing && !scrubbing) {
      t = (t + dt * speed) % duration;
      dirty = true;
    }
    if (controls.update()) dirty = true; // the orbit's damping still moving
    if (dirty) {
      dirty = false;
      pose(t);
      place();
      followed.set(points[0].x, centre.y, points[0].z);
      const shift = followed.clone().sub(controls.target).setY(0);
      if (shift.lengthSq() > 1e-12) {
        camera.position.add(shift);
        controls.target.add(shift);
        controls.update();
      }
      if (!scrubbing) scrub.value = String(Math.round((t / duration) * 1000));
      timeText.textContent = `${t.toFixed(2)} / ${duration.toFixed(2)} s`;
      renderer.render(scene, camera);
      document.body.dataset.time = t.toFixed(3);
    }
    requestAnimationFrame(frame);
  }
  setPlaying(true);
  requestAnimationFrame(frame);
}

main().catch((err) => fail("The player failed: " + err.message));
