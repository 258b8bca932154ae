#include "src/export/skeleton_view.h"

namespace ms::exporter {

const std::string& skeleton_view_script() {
  static const std::string script = R"JS(
class SkeletonView {
  constructor(canvas, parents) {
    this.canvas = canvas;
    this.context = canvas.getContext('2d');
    this.parents = parents;
    this.yaw = 0.6;
    this.pitch = 0.35;
    this.zoom = 1;
    let drag = null;
    canvas.addEventListener('mousedown', (e) => { drag = [e.clientX, e.clientY, this.yaw, this.pitch]; });
    window.addEventListener('mouseup', () => { drag = null; });
    window.addEventListener('mousemove', (e) => {
      if (!drag) return;
      this.yaw = drag[2] + (e.clientX - drag[0]) / 200;
      this.pitch = Math.max(-1.2, Math.min(1.2, drag[3] + (e.clientY - drag[1]) / 200));
    });
    canvas.addEventListener('wheel', (e) => {
      e.preventDefault();
      this.zoom = Math.max(0.3, Math.min(4, this.zoom * Math.exp(-e.deltaY / 500)));
    }, { passive: false });
  }
  // Screen position of p (mm) for a camera looking at (cx, 0, cz).
  project(p, cx, cz) {
    const x = (p[0] - cx) / 1000, y = p[1] / 1000, z = (p[2] - cz) / 1000;
    const x1 = Math.cos(this.yaw) * x - Math.sin(this.yaw) * z, z1 = Math.sin(this.yaw) * x + Math.cos(this.yaw) * z;
    const y2 = Math.cos(this.pitch) * y - Math.sin(this.pitch) * z1;
    const s = this.zoom * this.canvas.height / 3.2;
    return [this.canvas.width / 2 + s * x1, this.canvas.height * 0.8 - s * y2];
  }
  line(a, b) {
    const c = this.context;
    c.beginPath(); c.moveTo(a[0], a[1]); c.lineTo(b[0], b[1]); c.stroke();
  }
  draw(frames, f) {
    const canvas = this.canvas, c = this.context;
    if (canvas.width !== canvas.clientWidth || canvas.height !== canvas.clientHeight) {
      canvas.width = canvas.clientWidth; canvas.height = canvas.clientHeight;
    }
    c.fillStyle = '#1d1f21'; c.fillRect(0, 0, canvas.width, canvas.height);
    if (!frames.length) return;
    const J = frames[Math.max(0, Math.min(frames.length - 1, f))], cx = J[0][0], cz = J[0][2];
    c.strokeStyle = '#444'; c.lineWidth = 1;
    const g = 500, gx = Math.round(cx / g) * g, gz = Math.round(cz / g) * g;
    for (let i = -6; i <= 6; i++) {
      this.line(this.project([gx + i * g, 0, gz - 6 * g], cx, cz), this.project([gx + i * g, 0, gz + 6 * g], cx, cz));
      this.line(this.project([gx - 6 * g, 0, gz + i * g], cx, cz), this.project([gx + 6 * g, 0, gz + i * g], cx, cz));
    }
    c.strokeStyle = '#88aaff'; c.beginPath();  // the root's trail on the floor
    for (let t = 0; t <= f && t < frames.length; t++) {
      const p = this.project([frames[t][0][0], 0, frames[t][0][2]], cx, cz);
      t ? c.lineTo(p[0], p[1]) : c.moveTo(p[0], p[1]);
    }
    c.stroke();
    c.lineWidth = 4; c.lineCap = 'round';
    this.parents.forEach((p, j) => {
      if (p < 0) return;
      c.strokeStyle = [1, 4, 7, 10, 13, 16, 18, 20].includes(j) ? '#f0a050' : '#e8e8e8';  // the left side
      this.line(this.project(J[p], cx, cz), this.project(J[j], cx, cz));
    });
  }
}
)JS";
  return script;
}

}  // namespace ms::exporter
