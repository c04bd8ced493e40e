// The dashboard: connects to the gateway's /api WebSocket, draws the arm from /arm.urdf and
// the telemetry, and submits and stops jobs. Every number of the arm comes from the URDF, and
// every limit from Welcome: the page restates none.
import {GatewayConnection, loadApiTypes} from './api.js';
import {JointPlots} from './plots.js';
import {ArmView, GRASP_COLOURS} from './scene.js';
import {parseUrdf, setServoOffsets} from './urdf.js';

const TELEMETRY_RATE_HZ = 20;
const RECONNECT_S = 2;
const JOBS_SHOWN = 50;
// A click on the table within this many object sizes of an object picks that object at its
// own x, y (a click on a ball's image meets the table plane behind its centre).
const SNAP_SIZES = 1.5;

const $ = (id) => document.getElementById(id);
const state = {
  welcome: null,
  telemetry: null,
  jobs: new Map(),
  pick: null,  // {x_mm, y_mm, z_mm, object: SceneObject}
  place: null,
  drawnServoDeg: null,
};
let view;
let plots;
let connection;
let roles;  // what each request needs, from api.proto (loadApiTypes)

function setText(id, text, cls) {
  const el = $(id);
  el.textContent = text;
  if (cls !== undefined) el.className = cls;
}

function notice(text, bad = false) {
  const el = $('notice');
  el.hidden = !text;
  el.textContent = text ?? '';
  el.className = bad ? 'notice bad' : 'notice';
}

function short(name) {
  return name.replace(/^[A-Z_]*?(STATE|KIND|ROLE)_/, '').toLowerCase().replace(/_/g, ' ');
}

function describeError(error) {
  if (!error || error.code === 'ERROR_CODE_UNSPECIFIED') return '';
  return `${error.code}: ${error.message}${error.field ? ` (${error.field})` : ''}`;
}

// --- connection

async function connectLoop() {
  const url = `${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/api`;
  try {
    await connection.connect(url, tokenFromUrl());
    await connection.request({subscribe: {rate_hz: TELEMETRY_RATE_HZ}});
    const list = await connection.request({
      list_jobs: {include_finished: true, max_jobs: JOBS_SHOWN},
    });
    for (const job of list.job_list?.jobs ?? []) state.jobs.set(job.job_id, job);
    renderJobs();
    notice(null);
  } catch (e) {
    notice(`gateway: ${e.message}; retrying in ${RECONNECT_S} s`, true);
  }
}

function onState({connected, reason}) {
  document.body.dataset.state = connected ? 'connected' : 'disconnected';
  setText(
      'connection', connected ? 'connected' : 'disconnected', connected ? 'pill ok' : 'pill bad');
  if (!connected) {
    notice(`gateway: ${reason}; reconnecting in ${RECONNECT_S} s`, true);
    setTimeout(connectLoop, RECONNECT_S * 1000);
  }
  updateControls();
}

function onWelcome(welcome) {
  state.welcome = welcome;
  const caps = welcome.capabilities;
  setText('backend', `${short(welcome.backend)} · ${welcome.backend_description}`);
  if (welcome.role && welcome.role !== 'ROLE_UNSPECIFIED')
    setText('role', `${short(welcome.role)} (${welcome.identity})`);
  const measured = [
    ['joints', caps.measured_joints],
    ['object poses', caps.object_poses],
    ['grasps', caps.grasp_state],
    ['gripper pose', caps.gripper_pose],
  ];
  const predicted = [
    ['object poses', caps.predicted_object_poses],
    ['grasps', caps.predicted_grasp_state],
  ].filter(([, has]) => has);
  setText('capabilities', measured.map(([n, has]) => `${has ? '✓' : '✗'} ${n}`).join('  ') +
      predicted.map(([n]) => `  ≈ ${n} (predicted)`).join(''));
  $('capabilities').title =
      'What this backend measures (Welcome.capabilities); what it cannot is computed from commands or not shown';
  // JSON leaves a 0 out: an uncalibrated servo has no servo_offset_deg.
  setServoOffsets(view.arm, welcome.limits.joints.map((j) => j.servo_offset_deg ?? 0));
  view.setWorkspace(welcome.workspace);
  view.setSceneObjects(welcome.scene_objects, caps.object_poses);
  $('predicted-note').hidden = caps.object_poses || welcome.scene_objects.length === 0;
  // A shadow twin follows the arm's setpoints: its objects move, but they are what should
  // happen, not what was seen.
  $('predicted-note').lastChild.textContent = caps.predicted_object_poses ?
      'predicted by the shadow twin, not measured' :
      'not measured: where the scene starts it';
  plots.setLimits(welcome.limits.joints, caps.measured_joints);
  buildSliders(welcome.limits.joints);
  updateControls();
}

// --- telemetry

function onTelemetry(t) {
  const first = state.telemetry === null;
  state.telemetry = t;
  const measured = state.welcome?.capabilities.measured_joints && t.measured_servo_deg.length > 0;
  state.drawnServoDeg = measured ? t.measured_servo_deg : t.commanded_servo_deg;
  view.setServoDegrees(state.drawnServoDeg);
  for (const o of t.objects) view.setObjectPose(o.name, o.pose, o.grasp);
  plots.add(t);
  if (first) slidersFromArm();

  document.body.dataset.estop = String(t.estop);
  setText(
      'estop-state', t.estop ? 'E-STOP ENGAGED' : 'e-stop clear', t.estop ? 'pill bad' : 'pill ok');
  const health = t.health;
  setText(
      'health', health.ok ? 'ok' : `fault: ${health.fault}`, health.ok ? 'pill ok' : 'pill bad');
  showLinkHealth(health);
  showJournal(t.journal);
  setText(
      'running',
      t.job_id ? `#${t.job_id} ${t.job_phase} ${(100 * t.job_progress).toFixed(0)} %` : 'idle',
  );
  const job = state.jobs.get(t.job_id);
  if (job && job.state === 'JOB_STATE_RUNNING') {
    // Redrawn when what the list shows changes (a whole per cent, the phase), not every frame.
    const shown = Math.round(100 * job.progress) !== Math.round(100 * t.job_progress) ||
        job.phase !== t.job_phase;
    job.progress = t.job_progress;
    job.phase = t.job_phase;
    if (shown) renderJobs();
  }
  setText(
      'queue',
      `${t.queued_jobs} queued (at most ${state.welcome?.limits.max_queue_depth ?? '?'})`,
  );
  updateControls();
}

// BackendHealth may carry the link's health (the Mega's serial link): whatever fields beyond
// ok and fault it has are shown as they come.
function showLinkHealth(health) {
  const extra = Object.entries(health).filter(
      ([k, v]) => k !== 'ok' && k !== 'fault' && v !== null && v !== undefined,
  );
  $('link-item').hidden = extra.length === 0;
  if (extra.length === 0) return;
  const flat = (value) => value && typeof value === 'object' ?
      Object.entries(value)
          .map(([k,
                 v]) => `${k} ${typeof v === 'number' && !Number.isInteger(v) ? v.toFixed(3) : v}`)
          .join(', ') :
      String(value);
  setText('link', extra.map(([k, v]) => `${k}: ${flat(v)}`).join(' · '));
}

// The job journal (JournalHealth): hidden without one; a fault (a write failed, or free space
// under journal.min_free_bytes) in red with the gateway's words.
function showJournal(j) {
  $('journal-item').hidden = !j || !j.enabled;
  if (!j || !j.enabled) return;
  const mib = (bytes) => (bytes / 1048576).toFixed(1);
  const free = `${mib(j.free_bytes)} MiB free (min ${mib(j.min_free_bytes)})`;
  const lacking = j.unjournaled_jobs > 0 ? `, ${j.unjournaled_jobs} job(s) not on record` : '';
  setText(
      'journal',
      j.accepting ? `ok, ${free}` :
                    `refusing jobs: ${j.fault} (retried every ${j.retry_interval_s} s)${lacking}`,
      j.accepting ? 'pill ok' : 'pill bad');
}

// --- jobs

function onJobEvent(event) {
  state.jobs.set(event.job.job_id, event.job);
  renderJobs();
}

function renderJobs() {
  const body = $('jobs');
  const jobs = [...state.jobs.values()].sort((a, b) => b.job_id - a.job_id).slice(0, JOBS_SHOWN);
  body.replaceChildren(
      ...jobs.map((job) => {
        const row = document.createElement('tr');
        row.dataset.jobId = job.job_id;
        row.dataset.state = job.state;
        const cell = (content, cls) => {
          const td = document.createElement('td');
          if (cls) td.className = cls;
          if (content instanceof Node)
            td.append(content);
          else
            td.textContent = content;
          row.append(td);
          return td;
        };
        cell(`#${job.job_id}`, 'num');
        cell(short(job.kind));
        cell(job.label);
        cell(job.submitted_by);
        cell(short(job.state), `state ${job.state}`);
        cell(
            job.state === 'JOB_STATE_RUNNING' ?
                `${job.phase} (${job.phase_index + 1}/${job.phase_count})` :
                job.phases.join(' → '),
        );
        const bar = document.createElement('span');
        bar.className = 'bar';
        const fill = document.createElement('div');
        const progress = job.state === 'JOB_STATE_SUCCEEDED' ? 1 : job.progress;
        fill.style.width = `${(100 * progress).toFixed(1)}%`;
        bar.append(fill);
        const p = cell(bar);
        p.append(` ${(100 * progress).toFixed(0)} %`);
        p.dataset.progress = progress;
        const notes = cell('');
        // Job.place_error_mm is set on a succeeded pick/place whose backend sees (or predicts)
        // the objects, which is when final_objects has them.
        if (job.kind === 'JOB_KIND_PICK_PLACE' && job.state === 'JOB_STATE_SUCCEEDED' &&
            job.final_objects.length > 0) {
          const div = document.createElement('div');
          div.className = 'placement';
          const predicted = job.final_objects.some((o) => o.predicted) ? ' (predicted)' : '';
          div.textContent = `placed ${job.place_error_mm.toFixed(1)} mm off${predicted}`;
          notes.append(div);
        }
        for (const w of job.warnings) {
          const div = document.createElement('div');
          div.className = 'warning';
          div.textContent = `⚠ ${w}`;
          notes.append(div);
        }
        const error = describeError(job.error);
        if (error) {
          const div = document.createElement('div');
          div.className = 'error';
          div.textContent = error;
          notes.append(div);
        }
        const actions = cell('');
        if (job.state === 'JOB_STATE_QUEUED' || job.state === 'JOB_STATE_RUNNING') {
          const cancel = document.createElement('button');
          cancel.textContent = 'Cancel';
          // Its own job needs cancel_job's needs_role; another's ROLE_ADMIN (api.proto says so:
          // the one rule the option cannot carry).
          const own = job.submitted_by === state.welcome?.identity;
          const reason = !connection.connected ? 'not connected to the gateway' :
              own ? roleBlocker(roles.needs.cancel_job, 'cancelling a job') :
                    roleBlocker('ROLE_ADMIN', 'cancelling another client\'s job');
          enable(cancel, reason);
          cancel.onclick = () =>
              connection.request({cancel_job: {job_id: job.job_id}})
                  .then((r) => r.body === 'error' && notice(describeError(r.error), true))
                  .catch((e) => notice(e.message, true));
          actions.append(cancel);
        }
        return row;
      }),
  );
}

async function submit(spec, resultId) {
  const el = $(resultId);
  try {
    const reply = await connection.request({submit_job: {spec}});
    if (reply.body === 'error') throw new Error(describeError(reply.error));
    const r = reply.submit_job_reply;
    if (r.state === 'JOB_STATE_REJECTED') {
      el.textContent = `refused: ${describeError(r.error)}`;
      el.className = 'result bad';
    } else {
      el.textContent = `queued as job #${r.job_id}`;
      el.className = 'result';
    }
  } catch (e) {
    el.textContent = e.message;
    el.className = 'result bad';
  }
}

// --- what a client may do now, and why not

// The gateway's token (auth.tokens), given as /#token=... : a fragment is never sent to the
// server in a request, so it stays out of its logs.
function tokenFromUrl() {
  return new URLSearchParams(location.hash.slice(1)).get('token') ?? '';
}

// Why this session's role (Welcome.role) may not do what needs `needed` (a request's
// needs_role, roles.needs), or '' if it may: the Role enum's numbers rank the roles. A gateway
// older than roles says ROLE_UNSPECIFIED (0): it refuses nothing by role.
function roleBlocker(needed, what) {
  const role = state.welcome?.role ?? 'ROLE_UNSPECIFIED';
  if (!roles.rank[role] || roles.rank[role] >= roles.rank[needed]) return '';
  return `${what} needs the ${short(needed)} role; this session is ${short(role)} ` +
      '(open the page as /#token=TOKEN with a token of that role)';
}

function jobBlockers() {
  if (!connection.connected) return 'not connected to the gateway';
  const role = roleBlocker(roles.needs.submit_job, 'submitting a job');
  if (role) return role;
  const t = state.telemetry;
  if (t?.estop)
    return 'the e-stop is engaged: reset it first (new jobs are refused with ESTOP_ACTIVE)';
  if (t && !t.health.ok) return `the backend reports a fault: ${t.health.fault}`;
  if (t?.journal?.enabled && !t.journal.accepting)
    return `the job journal refuses new jobs (JOURNAL_FAULT): ${t.journal.fault}`;
  if (t && state.welcome && t.queued_jobs >= state.welcome.limits.max_queue_depth)
    return `the job queue is full (${
        state.welcome.limits.max_queue_depth} queued): wait for a job to finish or cancel one`;
  return '';
}

function enable(button, reason) {
  button.disabled = Boolean(reason);
  button.title = reason;
}

function updateControls() {
  const blocked = jobBlockers();
  let pickPlace = blocked;
  if (!pickPlace && state.welcome?.scene_objects.length === 0)
    pickPlace =
        'this backend knows no objects (Welcome.scene_objects is empty): no pick height to use';
  else if (!pickPlace && !state.pick)
    pickPlace = 'click the table at the object to pick';
  else if (!pickPlace && !state.place)
    pickPlace = 'click the table where it goes';
  enable($('submit-pick-place'), pickPlace);
  setText('pick-place-reason', pickPlace, blocked ? 'reason bad' : 'reason');
  enable($('submit-joint-move'), blocked);
  enable($('home'), blocked);
  setText('joint-move-reason', blocked, 'reason bad');
  const estop = state.telemetry?.estop;
  enable(
      $('reset-estop'),
      !connection.connected ? 'not connected to the gateway' :
          !estop            ? 'the e-stop is not engaged' :
                              roleBlocker(roles.needs.reset_estop, 'resetting the e-stop'),
  );
  // An observer cannot engage the e-stop: greyed with the reason rather than refused on click.
  enable($('estop'), roleBlocker(roles.needs.estop, 'the e-stop'));
}

// --- pick and place by clicking the table

function objectsNow() {
  const poses = new Map((state.telemetry?.objects ?? []).map((o) => [o.name, o.pose]));
  return (state.welcome?.scene_objects ?? [])
      .map((o) => ({scene: o, pose: poses.get(o.name) ?? o.pose}));
}

function onTableClick(point) {
  const objects = objectsNow();
  if (objects.length === 0) return;
  const distance = (o) => Math.hypot(o.pose.x_mm - point.x_mm, o.pose.y_mm - point.y_mm);
  if (!state.pick || state.place) {
    const nearest = objects.reduce((a, b) => (distance(b) < distance(a) ? b : a));
    const size = Math.max(nearest.scene.size_x_mm, nearest.scene.size_y_mm);
    const snap = distance(nearest) <= SNAP_SIZES * size;
    state.pick = {
      x_mm: snap ? nearest.pose.x_mm : point.x_mm,
      y_mm: snap ? nearest.pose.y_mm : point.y_mm,
      z_mm: nearest.scene.pick_z_mm,
      object: nearest.scene,
      snapped: snap,
    };
    state.place = null;
  } else {
    state.place = {x_mm: point.x_mm, y_mm: point.y_mm, z_mm: state.pick.z_mm};
  }
  showPoints();
}

function fmt(p) {
  return `(${p.x_mm.toFixed(0)}, ${p.y_mm.toFixed(0)}, ${p.z_mm.toFixed(0)}) mm`;
}

function showPoints() {
  const p = state.pick;
  setText(
      'pick-point',
      p ? `${fmt(p)} ${p.object.name}${p.snapped ? ' (at the object)' : ''}` : 'click the table',
  );
  setText('place-point', state.place ? fmt(state.place) : p ? 'click the table' : '-');
  view.setMarker('pick', state.pick);
  view.setMarker('place', state.place);
  updateControls();
}

function submitPickPlace() {
  const {pick, place} = state;
  const point = ({x_mm, y_mm, z_mm}) => ({x_mm, y_mm, z_mm});
  submit(
      {
        pick_place: {pick: point(pick), place: point(place), object: pick.object.kind},
        label: `web: ${pick.object.name} to (${place.x_mm.toFixed(0)}, ${place.y_mm.toFixed(0)})`,
      },
      'pick-place-result',
  );
}

// --- joint move sliders, from Welcome.limits.joints

function buildSliders(joints) {
  const box = $('sliders');
  box.replaceChildren();
  for (const [i, limit] of joints.entries()) {
    const label = document.createElement('label');
    label.textContent = `${limit.channel} ${limit.name}`;
    label.htmlFor = `slider-${i}`;
    const input = document.createElement('input');
    input.type = 'range';
    input.id = `slider-${i}`;
    input.min = limit.min_servo_deg;
    input.max = limit.max_servo_deg;
    input.step = 1;
    input.value = limit.home_servo_deg;
    input.title = `${limit.min_servo_deg}..${limit.max_servo_deg} servo degrees, home ${
        limit.home_servo_deg}`;
    const value = document.createElement('span');
    value.className = 'val';
    const show = () => (value.textContent = `${Number(input.value).toFixed(0)}°`);
    input.oninput = show;
    show();
    box.append(label, input, value);
  }
}

function sliderInputs() {
  return [...$('sliders').querySelectorAll('input[type=range]')];
}

function slidersFromArm() {
  const commanded = state.telemetry?.commanded_servo_deg ?? [];
  sliderInputs().forEach((input, i) => {
    if (commanded[i] !== undefined) input.value = Math.round(commanded[i]);
    input.oninput();
  });
}

// --- e-stop: always shown, always clickable; Esc does the same

async function estop() {
  try {
    const reply = await connection.request({estop: {reason: 'the web dashboard\'s E-STOP button'}});
    if (reply.body === 'error') throw new Error(describeError(reply.error));
    notice('e-stop engaged: the arm holds where it is; Reset e-stop before the next job');
  } catch (e) {
    notice(`the e-stop did not reach the gateway (${e.message}): use the arm's power switch`, true);
  }
}

async function resetEstop() {
  try {
    const reply = await connection.request({reset_estop: {}});
    if (reply.body === 'error') throw new Error(describeError(reply.error));
    notice(null);
  } catch (e) {
    notice(`reset e-stop: ${e.message}`, true);
  }
}

function wireControls() {
  $('estop').onclick = estop;
  window.addEventListener('keydown', (e) => {
    if (e.key === 'Escape') estop();
  });
  $('reset-estop').onclick = resetEstop;
  $('clear-points').onclick = () => {
    state.pick = state.place = null;
    showPoints();
  };
  $('submit-pick-place').onclick = submitPickPlace;
  $('submit-joint-move').onclick = () => submit(
      {
        joint_move: {servo_deg: sliderInputs().map((s) => Number(s.value))},
        label: 'web: joint move'
      },
      'joint-move-result',
  );
  $('sliders-from-arm').onclick = slidersFromArm;
  $('home').onclick = () => submit({home: {}, label: 'web: home'}, 'joint-move-result');

  // A click (not a drag, which orbits the camera) on the table sets a point.
  const canvas = view.renderer.domElement;
  let down = null;
  canvas.addEventListener('pointerdown', (e) => (down = {x: e.clientX, y: e.clientY}));
  canvas.addEventListener('pointerup', (e) => {
    if (!down || Math.hypot(e.clientX - down.x, e.clientY - down.y) > 4) return;
    down = null;
    const point = view.tablePointAt(e.clientX, e.clientY);
    if (point) onTableClick(point);
  });
}

async function start() {
  try {
    const [types, urdfText] = await Promise.all([
      loadApiTypes(),
      fetch('arm.urdf').then((r) => {
        if (!r.ok) throw new Error(`/arm.urdf: ${r.status}`);
        return r.text();
      }),
    ]);
    const arm = parseUrdf(urdfText);
    roles = types.roles;
    view = new ArmView($('view'), arm);
    plots = new JointPlots($('plots'));
    connection = new GatewayConnection(types, 'web dashboard');
    connection.addEventListener('state', (e) => onState(e.detail));
    connection.addEventListener('welcome', (e) => onWelcome(e.detail));
    connection.addEventListener('telemetry', (e) => onTelemetry(e.detail));
    connection.addEventListener('job_event', (e) => onJobEvent(e.detail));
    connection.addEventListener('error', (e) => notice(describeError(e.detail), true));
    wireControls();
    updateControls();
    // For the browser tests and for scripting the page from its console.
    window.dashboard = {
      state,
      arm,
      roles,
      projection: () => view.projection(),
      graspColours: GRASP_COLOURS,
      objectsDrawn: () => Object.fromEntries(
          [...view.objects].map(
              ([name, o]) =>
                  [name,
                   {
                     x_mm: o.mesh.position.x * 1000,
                     y_mm: o.mesh.position.y * 1000,
                     z_mm: o.mesh.position.z * 1000,
                     colour: o.material.color.getHex(),
                     predicted: o.predicted,
                   },
    ]),
          ),
    };
    await connectLoop();
  } catch (e) {
    document.body.dataset.state = 'error';
    notice(`the dashboard could not start: ${e.message}`, true);
    throw e;
  }
}

start();
