// Pose arithmetic for the pose tools. A pose is camera-from-object, X_cam = R X_obj + t (mm),
// R row-major as in BOP's cam_R_m2c. Every change rotates about, or moves, the ossicles' centroid
// as the camera sees it, so the mesh turns in place instead of swinging about the CT origin.

export const DEG = Math.PI / 180;

export function matmul(a, b) {
  const c = new Array(9).fill(0);
  for (let i = 0; i < 3; i++)
    for (let j = 0; j < 3; j++)
      for (let k = 0; k < 3; k++) c[3 * i + j] += a[3 * i + k] * b[3 * k + j];
  return c;
}

export function apply(R, p) {
  return [0, 1, 2].map((i) => R[3 * i] * p[0] + R[3 * i + 1] * p[1] + R[3 * i + 2] * p[2]);
}

// Rotation by `angle` (radians) about the unit `axis` (Rodrigues).
export function axisAngle(axis, angle) {
  const [x, y, z] = axis, c = Math.cos(angle), s = Math.sin(angle), C = 1 - c;
  return [
    c + x * x * C, x * y * C - z * s, x * z * C + y * s,
    y * x * C + z * s, c + y * y * C, y * z * C - x * s,
    z * x * C - y * s, z * y * C + x * s, c + z * z * C,
  ];
}

// Camera-frame position of object point p.
export function toCamera(pose, p) {
  const q = apply(pose.R, p);
  return [q[0] + pose.t[0], q[1] + pose.t[1], q[2] + pose.t[2]];
}

export function project(K, pose, p) {
  const q = toCamera(pose, p);
  if (q[2] <= 0) return null;
  return [K.fx * q[0] / q[2] + K.cx, K.fy * q[1] / q[2] + K.cy];
}

// Rotate the pose by camera-frame rotation D about the camera-frame point c:
// X' = D (X - c) + c, so R' = D R and t' = D (t - c) + c.
export function rotateAbout(pose, D, c) {
  const d = apply(D, [pose.t[0] - c[0], pose.t[1] - c[1], pose.t[2] - c[2]]);
  return { R: matmul(D, pose.R), t: [d[0] + c[0], d[1] + c[1], d[2] + c[2]] };
}

export function translate(pose, d) {
  return { R: pose.R.slice(), t: [pose.t[0] + d[0], pose.t[1] + d[1], pose.t[2] + d[2]] };
}

// Euler angles (degrees) of R = Rz(rz) Ry(ry) Rx(rx), and back: the numeric fields.
export function toEuler(R) {
  const ry = Math.asin(Math.max(-1, Math.min(1, -R[6])));
  const rx = Math.atan2(R[7], R[8]);
  const rz = Math.atan2(R[3], R[0]);
  return [rx / DEG, ry / DEG, rz / DEG];
}

export function fromEuler(rx, ry, rz) {
  const X = axisAngle([1, 0, 0], rx * DEG), Y = axisAngle([0, 1, 0], ry * DEG), Z = axisAngle([0, 0, 1], rz * DEG);
  return matmul(Z, matmul(Y, X));
}

export function fromBop(b) { return { R: b.cam_R_m2c.slice(), t: b.cam_t_m2c.slice() }; }
export function toBop(p) { return { cam_R_m2c: p.R.slice(), cam_t_m2c: p.t.slice() }; }

// Whether two poses agree to `tol` in every entry of R and t (mm).
export function samePose(a, b, tol) {
  return a.R.every((x, i) => Math.abs(x - b.R[i]) <= tol) && a.t.every((x, i) => Math.abs(x - b.t[i]) <= tol);
}

export function angleBetween(a, b) {
  // angle of a^T b
  let tr = 0;
  for (let i = 0; i < 3; i++) for (let k = 0; k < 3; k++) tr += a.R[3 * k + i] * b.R[3 * k + i];
  return Math.acos(Math.max(-1, Math.min(1, (tr - 1) / 2))) / DEG;
}

// The fine-step keys (docs/annotate.md): translation in mm along the camera's axes, rotation in
// degrees about the camera's axes through the ossicles' centroid. Shift x10, Alt x0.1.
export const KEYS = {
  ArrowLeft: ["t", 0, -0.01], ArrowRight: ["t", 0, 0.01],
  ArrowUp: ["t", 1, -0.01], ArrowDown: ["t", 1, 0.01],
  r: ["t", 2, -0.1], f: ["t", 2, 0.1],
  w: ["r", 0, 0.1], s: ["r", 0, -0.1],
  a: ["r", 1, -0.1], d: ["r", 1, 0.1],
  q: ["r", 2, -0.1], e: ["r", 2, 0.1],
};

const AXES = [[1, 0, 0], [0, 1, 0], [0, 0, 1]];

export function keyStep(pose, centroidObj, key, factor) {
  const k = KEYS[key];
  if (!k) return null;
  const [kind, axis, step] = k;
  if (kind === "t") {
    const d = [0, 0, 0];
    d[axis] = step * factor;
    return translate(pose, d);
  }
  return rotateAbout(pose, axisAngle(AXES[axis], step * factor * DEG), toCamera(pose, centroidObj));
}
