// Live joint plots: one strip per servo (M1..M6), commanded and measured servo degrees over the
// last WINDOW_S seconds of wall time, the servo's range from Welcome.limits.joints shaded
// outside its limits and its home marked.
const WINDOW_S = 20;
const COMMANDED = '#e8730c';
const MEASURED = '#2563eb';

export class JointPlots {
  constructor(container) {
    this.container = container;
    this.samples = [];
    this.strips = [];
    this.dirty = false;
    const loop = () => {
      if (this.dirty) this.draw();
      this.dirty = false;
      requestAnimationFrame(loop);
    };
    requestAnimationFrame(loop);
  }

  setLimits(joints, measures) {
    this.container.replaceChildren();
    this.measures = measures;
    this.strips = joints.map((limit) => {
      const strip = document.createElement('div');
      strip.className = 'plot';
      const label = document.createElement('div');
      label.className = 'plot-label';
      label.innerHTML = `<b>${limit.channel}</b> ${limit.name}<span class="plot-value"></span>`;
      const canvas = document.createElement('canvas');
      strip.append(label, canvas);
      this.container.appendChild(strip);
      return {limit, canvas, value: label.querySelector('.plot-value')};
    });
    this.samples = [];
  }

  add(telemetry) {
    this.samples.push({
      t: telemetry.wall_time_s,
      commanded: telemetry.commanded_servo_deg,
      measured: telemetry.measured_servo_deg,
    });
    const oldest = telemetry.wall_time_s - WINDOW_S;
    while (this.samples.length > 0 && this.samples[0].t < oldest) this.samples.shift();
    this.dirty = true;
  }

  draw() {
    const last = this.samples[this.samples.length - 1];
    if (!last) return;
    this.strips.forEach((strip, i) => {
      const {canvas, limit} = strip;
      const w = canvas.clientWidth;
      const h = canvas.clientHeight;
      if (canvas.width !== w || canvas.height !== h) {
        canvas.width = w;
        canvas.height = h;
      }
      const ctx = canvas.getContext('2d');
      ctx.clearRect(0, 0, w, h);
      // Servo degrees 0..180 is the travel of every channel; the limits inside it are shaded.
      const span = Math.max(180, limit.max_servo_deg);
      const y = (deg) => h - 2 - ((h - 4) * deg) / span;
      const x = (t) => w - ((last.t - t) / WINDOW_S) * w;
      ctx.fillStyle = 'rgba(216, 48, 48, 0.12)';
      ctx.fillRect(0, y(span), w, y(limit.max_servo_deg) - y(span));
      ctx.fillRect(0, y(limit.min_servo_deg), w, y(0) - y(limit.min_servo_deg));
      ctx.strokeStyle = 'rgba(216, 48, 48, 0.6)';
      ctx.setLineDash([]);
      for (const deg of [limit.min_servo_deg, limit.max_servo_deg]) {
        ctx.beginPath();
        ctx.moveTo(0, y(deg));
        ctx.lineTo(w, y(deg));
        ctx.stroke();
      }
      ctx.strokeStyle = 'rgba(0, 0, 0, 0.2)';
      ctx.setLineDash([2, 3]);
      ctx.beginPath();
      ctx.moveTo(0, y(limit.home_servo_deg));
      ctx.lineTo(w, y(limit.home_servo_deg));
      ctx.stroke();
      const line = (key, colour, dash) => {
        ctx.strokeStyle = colour;
        ctx.lineWidth = 1.5;
        ctx.setLineDash(dash);
        ctx.beginPath();
        let started = false;
        for (const s of this.samples) {
          const v = s[key][i];
          if (v === undefined) continue;
          if (started)
            ctx.lineTo(x(s.t), y(v));
          else
            ctx.moveTo(x(s.t), y(v));
          started = true;
        }
        ctx.stroke();
        ctx.lineWidth = 1;
      };
      line('commanded', COMMANDED, []);
      if (this.measures) line('measured', MEASURED, [4, 2]);
      const c = last.commanded[i];
      const m = last.measured[i];
      strip.value.textContent = c === undefined ?
          '' :
          ` cmd ${c.toFixed(1)}°` + (m === undefined ? '' : `  meas ${m.toFixed(1)}°`) +
              `  [${limit.min_servo_deg}..${limit.max_servo_deg}]`;
    });
  }
}
