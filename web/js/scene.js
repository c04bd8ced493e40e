// The 3D view: the table (z = 0, z up, the API's world frame), the arm built from the URDF's
// links and joint frames, and the scene's objects where telemetry puts them. Units inside are
// metres (the URDF's); the API's millimetres are divided by 1000 on the way in.
import * as THREE from '../vendor/three/three.module.js';
import {OrbitControls} from '../vendor/three/addons/OrbitControls.js';

import {jointPositionsFromServo} from './urdf.js';

export const ARM_COLOUR = 0xe8730c;
const BASE_COLOUR = 0x4a4f57;
const TABLE_COLOUR = 0xdedad0;
export const GRASP_COLOURS = {
  GRASP_STATE_FREE: 0x3b7dd8,
  GRASP_STATE_TOUCHED: 0x14a3a0,
  GRASP_STATE_HELD: 0x2e9e44,
  GRASP_STATE_SLIPPING: 0xc23fc0,
  GRASP_STATE_DROPPED: 0xd83030,
  GRASP_STATE_UNSPECIFIED: 0x8a8f98,
};

function shapeMesh(shape, material) {
  const g = shape.geometry;
  let geometry;
  if (g.type === 'box')
    geometry = new THREE.BoxGeometry(g.size[0], g.size[1], g.size[2]);
  else if (g.type === 'sphere')
    geometry = new THREE.SphereGeometry(g.radius, 32, 16);
  else {
    geometry = new THREE.CylinderGeometry(g.radius, g.radius, g.length, 40);
    geometry.rotateX(Math.PI / 2);  // three's cylinders run along y, URDF's along z
  }
  const mesh = new THREE.Mesh(geometry, material);
  placeByOrigin(mesh, shape.origin);
  return mesh;
}

// URDF rpy is fixed-axis roll, pitch, yaw: R = Rz(yaw) Ry(pitch) Rx(roll).
function placeByOrigin(object, origin) {
  object.position.set(...origin.xyz);
  object.rotation.set(origin.rpy[0], origin.rpy[1], origin.rpy[2], 'ZYX');
}

function softwareRendered() {
  const gl = document.createElement('canvas').getContext('webgl2');
  const info = gl?.getExtension('WEBGL_debug_renderer_info');
  const renderer = info ? gl.getParameter(info.UNMASKED_RENDERER_WEBGL) : '';
  gl?.getExtension('WEBGL_lose_context')?.loseContext();
  return /swiftshader|llvmpipe|software/i.test(renderer);
}

export class ArmView {
  constructor(container, arm) {
    this.container = container;
    this.arm = arm;
    // Multisampling costs a software renderer (a browser without a GPU: CI's) most of a core.
    this.renderer = new THREE.WebGLRenderer({antialias: !softwareRendered()});
    this.renderer.setPixelRatio(window.devicePixelRatio);
    container.appendChild(this.renderer.domElement);

    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0xf3f4f6);
    this.camera = new THREE.PerspectiveCamera(40, 1, 0.01, 20);
    this.camera.up.set(0, 0, 1);
    this.camera.position.set(0.75, -0.95, 0.7);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.target.set(0, 0, 0.15);
    this.controls.update();

    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x8a8a80, 2.2));
    const sun = new THREE.DirectionalLight(0xffffff, 1.6);
    sun.position.set(0.6, -0.8, 1.5);
    this.scene.add(sun);

    this.buildArm();
    this.objects = new Map();
    this.markers = new THREE.Group();
    this.scene.add(this.markers);

    new ResizeObserver(() => this.resize()).observe(container);
    this.resize();
    // Drawn on demand (telemetry, orbiting, a resize), at most once a frame: a software
    // renderer (a browser without a GPU) would spend a core redrawing an unchanged scene.
    this.controls.addEventListener('change', () => this.invalidate());
    this.framesDrawn = 0;
  }

  invalidate() {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => {
      this.pending = false;
      this.renderer.render(this.scene, this.camera);
      this.framesDrawn++;
    });
  }

  resize() {
    const {clientWidth: w, clientHeight: h} = this.container;
    if (w === 0 || h === 0) return;
    this.renderer.setSize(w, h);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.invalidate();
  }

  // Each joint: a frame at its origin in the parent link, and inside it a frame moved along
  // or about its axis; the child link hangs from that.
  buildArm() {
    const armMaterial = new THREE.MeshLambertMaterial({color: ARM_COLOUR});
    const baseMaterial = new THREE.MeshLambertMaterial({color: BASE_COLOUR});
    const linkGroups = new Map();
    for (const link of this.arm.links.values()) {
      const group = new THREE.Group();
      group.name = link.name;
      // The links that sit on the table (the floor guard's exempt ones) are the base's colour.
      const onTable = link.name === this.arm.rootLink;
      for (const shape of link.shapes)
        group.add(shapeMesh(shape, onTable ? baseMaterial : armMaterial));
      linkGroups.set(link.name, group);
    }
    this.jointMotion = new Map();
    for (const joint of this.arm.joints) {
      const frame = new THREE.Group();
      placeByOrigin(frame, joint.origin);
      const motion = new THREE.Group();
      frame.add(motion);
      motion.add(linkGroups.get(joint.child));
      linkGroups.get(joint.parent).add(frame);
      this.jointMotion.set(joint.name, {joint, motion, axis: new THREE.Vector3(...joint.axis)});
    }
    this.armRoot = linkGroups.get(this.arm.rootLink);
    this.linkGroups = linkGroups;
    this.scene.add(this.armRoot);
  }

  setServoDegrees(servoDeg) {
    const positions = jointPositionsFromServo(this.arm, servoDeg);
    for (const [name, value] of positions) {
      const entry = this.jointMotion.get(name);
      if (!entry) continue;
      if (entry.joint.type === 'prismatic')
        entry.motion.position.copy(entry.axis).multiplyScalar(value);
      else if (entry.joint.type !== 'fixed')
        entry.motion.quaternion.setFromAxisAngle(entry.axis, value);
    }
    this.invalidate();
  }

  // The table top, its workspace circle and the cylinder about the base the planner refuses,
  // all from Welcome.workspace.
  setWorkspace(workspace) {
    this.table?.removeFromParent();
    const r = workspace.radius_mm / 1000;
    const table = new THREE.Group();
    const top = new THREE.Mesh(
        new THREE.PlaneGeometry(2.4 * r, 2.4 * r),
        new THREE.MeshLambertMaterial({color: TABLE_COLOUR}),
    );
    table.add(top);
    const grid = new THREE.GridHelper(2.4 * r, 24, 0xb9b4a6, 0xcbc6b8);
    grid.rotateX(Math.PI / 2);
    grid.position.z = 0.0005;
    table.add(grid);
    const ring = (radius, colour) => {
      const curve = new THREE.EllipseCurve(0, 0, radius, radius);
      const line = new THREE.LineLoop(
          new THREE.BufferGeometry().setFromPoints(curve.getPoints(128)),
          new THREE.LineBasicMaterial({color: colour}),
      );
      line.position.z = 0.001;
      return line;
    };
    table.add(ring(r, 0x5f8f5f));
    table.add(ring(workspace.cylinder_radius_mm / 1000, 0xa05a5a));
    const axes = new THREE.AxesHelper(0.08);
    axes.position.set(-1.1 * r, -1.1 * r, 0.001);
    table.add(axes);
    this.table = table;
    this.tableTop = top;
    this.scene.add(table);
    this.invalidate();
  }

  // Welcome.scene_objects: their shapes; poses follow telemetry. Without object poses the
  // object is drawn translucent at where the scene starts it: a prediction, not a measurement.
  setSceneObjects(sceneObjects, measured) {
    for (const o of this.objects.values()) o.mesh.removeFromParent();
    this.objects.clear();
    for (const object of sceneObjects) {
      const size = [object.size_x_mm, object.size_y_mm, object.size_z_mm].map((v) => v / 1000);
      const geometry = object.kind === 'OBJECT_KIND_BALL' ?
          new THREE.SphereGeometry(size[0] / 2, 32, 16) :
          new THREE.BoxGeometry(...size);
      const material = new THREE.MeshLambertMaterial({
        color: GRASP_COLOURS.GRASP_STATE_UNSPECIFIED,
        transparent: !measured,
        opacity: measured ? 1 : 0.35,
      });
      const mesh = new THREE.Mesh(geometry, material);
      this.scene.add(mesh);
      this.objects.set(object.name, {mesh, material, predicted: !measured});
      this.setObjectPose(object.name, object.pose, measured ? 'GRASP_STATE_UNSPECIFIED' : null);
    }
  }

  setObjectPose(name, pose, grasp) {
    const entry = this.objects.get(name);
    if (!entry || !pose) return;
    entry.mesh.position.set(pose.x_mm / 1000, pose.y_mm / 1000, pose.z_mm / 1000);
    const q = new THREE.Quaternion(pose.qx, pose.qy, pose.qz, pose.qw);
    if (q.lengthSq() > 0) entry.mesh.quaternion.copy(q.normalize());
    if (grasp)
      entry.material.color.setHex(GRASP_COLOURS[grasp] ?? GRASP_COLOURS.GRASP_STATE_UNSPECIFIED);
    this.invalidate();
  }

  // The pick and place marks on the table (mm), or null to clear one.
  setMarker(kind, point) {
    const old = this.markers.getObjectByName(kind);
    old?.removeFromParent();
    this.invalidate();
    if (!point) return;
    const colour = kind === 'pick' ? 0x1f9d55 : 0x2563eb;
    const mark = new THREE.Group();
    mark.name = kind;
    const ring = new THREE.Mesh(
        new THREE.RingGeometry(0.012, 0.017, 40),
        new THREE.MeshBasicMaterial({color: colour, side: THREE.DoubleSide}),
    );
    mark.add(ring);
    const stem = new THREE.Mesh(
        new THREE.CylinderGeometry(0.0015, 0.0015, point.z_mm / 1000, 8),
        new THREE.MeshBasicMaterial({color: colour}),
    );
    stem.rotateX(Math.PI / 2);
    stem.position.z = point.z_mm / 2000;
    mark.add(stem);
    mark.position.set(point.x_mm / 1000, point.y_mm / 1000, 0.0015);
    this.markers.add(mark);
    this.invalidate();
  }

  // Where a click at (clientX, clientY) meets the table plane z = 0, in mm; null if the ray
  // misses it (above the horizon).
  tablePointAt(clientX, clientY) {
    const rect = this.renderer.domElement.getBoundingClientRect();
    const ndc = new THREE.Vector2(
        ((clientX - rect.left) / rect.width) * 2 - 1,
        -((clientY - rect.top) / rect.height) * 2 + 1,
    );
    const raycaster = new THREE.Raycaster();
    raycaster.setFromCamera(ndc, this.camera);
    const hit = new THREE.Vector3();
    if (!raycaster.ray.intersectPlane(new THREE.Plane(new THREE.Vector3(0, 0, 1), 0), hit))
      return null;
    return {x_mm: hit.x * 1000, y_mm: hit.y * 1000};
  }

  // For the browser tests and anyone scripting the page: the camera's view-projection matrix
  // (column-major, world metres to clip space) and the canvas' place on the page in CSS pixels.
  projection() {
    this.camera.updateMatrixWorld();
    const m = new THREE.Matrix4().multiplyMatrices(
        this.camera.projectionMatrix,
        this.camera.matrixWorldInverse,
    );
    const rect = this.renderer.domElement.getBoundingClientRect();
    return {
      view_projection: m.elements.slice(),
      left: rect.left,
      top: rect.top,
      width: rect.width,
      height: rect.height,
    };
  }
}
