// The mesh view (three.js): the boundary surface shaded, orbit (rotate / zoom / pan), a clip plane
// across one axis that cuts the surface away and shows the tetrahedra it crosses, colour by region
// or by the tetrahedron's minimum dihedral angle. Scene coordinates are the mesh's own: LPS mm.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { COLOURS } from './slices.js';
import { boundaryFaces } from './vtu.js';

function dihedralColour(deg) {
  // red (0 degrees) -> yellow (35) -> green (70 and up)
  const t = Math.max(0, Math.min(1, deg / 70));
  return t < 0.5 ? [1, 2 * t, 0] : [2 - 2 * t, 1, 0];
}

export class MeshView {
  constructor(container, mesh) {
    this.mesh = mesh;
    this.mode = 'region';
    this.faces = boundaryFaces(mesh);
    this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(1);
    this.renderer.setSize(container.clientWidth || 512, 420);
    this.renderer.localClippingEnabled = true;
    this.renderer.setClearColor(0x202830);
    container.appendChild(this.renderer.domElement);
    this.scene = new THREE.Scene();
    this.scene.add(new THREE.AmbientLight(0xffffff, 0.45));
    const sun = new THREE.DirectionalLight(0xffffff, 1.6);
    this.camera = new THREE.PerspectiveCamera(40, this.renderer.domElement.width / this.renderer.domElement.height, 0.1, 1e5);
    this.camera.add(sun);
    sun.position.set(0.3, 0.5, 1);
    this.scene.add(this.camera);
    // bounds
    const P = mesh.points, lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
    for (let v = 0; v < mesh.nv; v++)
      for (let a = 0; a < 3; a++) { lo[a] = Math.min(lo[a], P[3 * v + a]); hi[a] = Math.max(hi[a], P[3 * v + a]); }
    this.lo = lo; this.hi = hi;
    const c = lo.map((l, a) => (l + hi[a]) / 2), r = Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) / 2 || 1;
    this.center = new THREE.Vector3(...c);
    // LPS: look from the patient's front (anterior is -y), head up (+z)
    this.camera.up.set(0, 0, 1);
    this.camera.position.set(c[0], c[1] - 2.4 * r, c[2]);
    this.camera.near = r / 100; this.camera.far = r * 100;
    this.camera.updateProjectionMatrix();
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.target.copy(this.center);
    this.controls.addEventListener('change', () => this.render());
    this.plane = new THREE.Plane(new THREE.Vector3(0, 0, -1), hi[2] + 1); // keeps z <= hi: nothing cut
    this.clipAxis = 2;
    this.clipOn = false;
    this.build();
    this.controls.update();
    this.render();
  }

  colourOf(t) {
    if (this.mode === 'dihedral') return dihedralColour(this.mesh.minDihedral[t]);
    const c = COLOURS[(Math.max(1, this.mesh.region[t]) - 1) % COLOURS.length];
    return [c[0] / 255, c[1] / 255, c[2] / 255];
  }

  triangles(list) { // [[a, b, c, t]] -> BufferGeometry with per-face colours
    const P = this.mesh.points, pos = new Float32Array(9 * list.length), col = new Float32Array(9 * list.length);
    list.forEach(([a, b, c, t], f) => {
      const k = this.colourOf(t);
      [a, b, c].forEach((v, j) => {
        for (let x = 0; x < 3; x++) { pos[9 * f + 3 * j + x] = P[3 * v + x]; col[9 * f + 3 * j + x] = k[x]; }
      });
    });
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(pos, 3));
    g.setAttribute('color', new THREE.BufferAttribute(col, 3));
    g.computeVertexNormals();
    return g;
  }

  build() {
    for (const o of [this.surface, this.inside, this.edges]) if (o) { this.scene.remove(o); o.geometry.dispose(); }
    const planes = this.clipOn ? [this.plane] : [];
    this.surface = new THREE.Mesh(this.triangles(this.faces), new THREE.MeshLambertMaterial({
      vertexColors: true, clippingPlanes: planes, side: THREE.DoubleSide,
    }));
    this.scene.add(this.surface);
    this.inside = this.edges = null;
    if (!this.clipOn) return;
    // the tetrahedra the plane crosses, whole, on the kept side of a slab one layer thick
    const T = this.mesh.tets, P = this.mesh.points, ax = this.clipAxis, at = this.clipAt;
    const tris = [];
    for (let t = 0; t < this.mesh.nt; t++) {
      let below = 0, above = 0;
      for (let j = 0; j < 4; j++) (P[3 * T[4 * t + j] + ax] <= at ? below++ : above++);
      if (!below || !above) continue;
      const v = [T[4 * t], T[4 * t + 1], T[4 * t + 2], T[4 * t + 3]];
      tris.push([v[1], v[2], v[3], t], [v[0], v[3], v[2], t], [v[0], v[1], v[3], t], [v[0], v[2], v[1], t]);
    }
    const g = this.triangles(tris);
    this.inside = new THREE.Mesh(g, new THREE.MeshLambertMaterial({ vertexColors: true, side: THREE.DoubleSide }));
    this.edges = new THREE.LineSegments(new THREE.WireframeGeometry(g), new THREE.LineBasicMaterial({ color: 0x111111 }));
    this.scene.add(this.inside, this.edges);
    this.insideCount = tris.length / 4;
  }

  setMode(mode) { this.mode = mode; this.build(); this.render(); }

  // clip at fraction f (0..1) of the mesh's extent along axis (0 x, 1 y, 2 z); f null: no clip
  setClip(axis, f) {
    this.clipOn = f !== null;
    if (this.clipOn) {
      this.clipAxis = axis;
      this.clipAt = this.lo[axis] + f * (this.hi[axis] - this.lo[axis]);
      const n = [0, 0, 0]; n[axis] = -1;
      this.plane.set(new THREE.Vector3(...n), this.clipAt); // keeps coordinate <= clipAt
    }
    this.build();
    this.render();
  }

  render() { this.renderer.render(this.scene, this.camera); }

  // canvas pixel (backing store) of an LPS point, through the camera the view renders with
  lpsToScreen(p) {
    const v = new THREE.Vector3(...p).project(this.camera), c = this.renderer.domElement;
    return { x: ((v.x + 1) / 2) * c.width, y: ((1 - v.y) / 2) * c.height, depth: v.z };
  }
}
