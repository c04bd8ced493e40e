// The arm as the gateway's /arm.urdf describes it: links with their collision (or visual)
// primitives, joints with their frames, axes and limits, and the <braccio:servo> calibration
// that turns servo degrees (Telemetry.commanded_servo_deg, M1..M6) into joint positions.
// Nothing here knows a number of the arm: every length, axis and offset comes from the file.

function numbers(text, count, fallback) {
  if (text == null || text.trim() === '') return fallback.slice();
  const values = text.trim().split(/\s+/).map(Number);
  if (values.length !== count || values.some((v) => !Number.isFinite(v)))
    throw new Error(`URDF: expected ${count} numbers, got "${text}"`);
  return values;
}

function childElements(element, name) {
  return Array.from(element.children).filter((c) => c.localName === name && !c.prefix);
}

function parseOrigin(element) {
  const origin = element ? childElements(element, 'origin')[0] : undefined;
  return {
    xyz: numbers(origin?.getAttribute('xyz'), 3, [0, 0, 0]),
    rpy: numbers(origin?.getAttribute('rpy'), 3, [0, 0, 0]),
  };
}

function parseGeometry(shape) {
  const geometry = childElements(shape, 'geometry')[0];
  const primitive = geometry && geometry.children[0];
  if (!primitive) return null;
  const attr = (n) => Number(primitive.getAttribute(n));
  switch (primitive.localName) {
    case 'box':
      return {type: 'box', size: numbers(primitive.getAttribute('size'), 3, [0, 0, 0])};
    case 'cylinder':
      return {type: 'cylinder', radius: attr('radius'), length: attr('length')};
    case 'sphere':
      return {type: 'sphere', radius: attr('radius')};
    default:
      return null;  // meshes are not drawn: this arm's URDF has primitives only
  }
}

// The <braccio:...> elements are namespaced extensions: read by prefix-independent local name
// and the namespace the <robot> declares for them.
function braccioChild(element, name, namespace) {
  return Array.from(element.children)
      .find(
          (c) => c.localName === name && c.namespaceURI === namespace,
      );
}

export function parseUrdf(text) {
  const doc = new DOMParser().parseFromString(text, 'application/xml');
  const error = doc.querySelector('parsererror');
  if (error) throw new Error(`URDF: not well-formed XML: ${error.textContent.slice(0, 200)}`);
  const robot = doc.documentElement;
  if (robot.localName !== 'robot') throw new Error('URDF: the root element is not <robot>');
  const namespace = robot.getAttribute('xmlns:braccio');

  const links = new Map();
  for (const link of childElements(robot, 'link')) {
    // Collision shapes are what the twin simulates; visuals where a link has no collision.
    let shapes = childElements(link, 'collision');
    if (shapes.length === 0) shapes = childElements(link, 'visual');
    links.set(link.getAttribute('name'), {
      name: link.getAttribute('name'),
      shapes: shapes.map((s) => ({origin: parseOrigin(s), geometry: parseGeometry(s)}))
                  .filter((s) => s.geometry),
    });
  }

  const joints = [];
  for (const joint of childElements(robot, 'joint')) {
    const limit = childElements(joint, 'limit')[0];
    const mimic = childElements(joint, 'mimic')[0];
    const servo = namespace ? braccioChild(joint, 'servo', namespace) : undefined;
    const type = joint.getAttribute('type');
    joints.push({
      name: joint.getAttribute('name'),
      type,
      parent: childElements(joint, 'parent')[0].getAttribute('link'),
      child: childElements(joint, 'child')[0].getAttribute('link'),
      origin: parseOrigin(joint),
      axis: numbers(childElements(joint, 'axis')[0]?.getAttribute('xyz'), 3, [1, 0, 0]),
      lower: limit ? Number(limit.getAttribute('lower')) : 0,
      upper: limit ? Number(limit.getAttribute('upper')) : 0,
      mimic: mimic ? {
        joint: mimic.getAttribute('joint'),
        multiplier: Number(mimic.getAttribute('multiplier') ?? 1),
        offset: Number(mimic.getAttribute('offset') ?? 0),
      } :
                     null,
      servo: servo ? {
        channel: servo.getAttribute('channel'),
        zeroDeg: Number(servo.getAttribute('zero_deg')),
        urdfZeroDeg: Number(servo.getAttribute('zero_deg')),
        sign: Number(servo.getAttribute('sign')),
        // Revolute: degrees to radians; prismatic: the file's metres per degree.
        unit: type === 'prismatic' ? Number(servo.getAttribute('metres_per_degree')) :
                                     Math.PI / 180,
      } :
                     null,
    });
  }

  const childLinks = new Set(joints.map((j) => j.child));
  const roots = [...links.keys()].filter((name) => !childLinks.has(name));
  if (roots.length !== 1)
    throw new Error(`URDF: expected one root link, found ${roots.join(', ')}`);

  // The servo channels in order (M1..M6), for mapping Telemetry's servo arrays.
  const servoJoints =
      joints.filter((j) => j.servo)
          .sort((a, b) => a.servo.channel.localeCompare(b.servo.channel, 'en', {numeric: true}));

  return {name: robot.getAttribute('name'), links, joints, rootLink: roots[0], servoJoints};
}

// One arm's calibration (Welcome.limits.joints[i].servo_offset_deg, M1..M6): each servo's zero
// moved from the URDF's, as the gateway's model moves it, so that servo degrees draw this arm.
export function setServoOffsets(arm, offsetsDeg) {
  arm.servoJoints.forEach((joint, i) => {
    joint.servo.zeroDeg = joint.servo.urdfZeroDeg + (offsetsDeg[i] ?? 0);
  });
}

// Joint positions (rad or m) by joint name, from servo degrees in channel order; mimic joints
// follow their master.
export function jointPositionsFromServo(arm, servoDeg) {
  const positions = new Map();
  arm.servoJoints.forEach((joint, i) => {
    const deg = servoDeg[i];
    if (deg === undefined || !Number.isFinite(deg)) return;
    positions.set(joint.name, joint.servo.sign * (deg - joint.servo.zeroDeg) * joint.servo.unit);
  });
  for (const joint of arm.joints) {
    if (joint.mimic && positions.has(joint.mimic.joint))
      positions.set(
          joint.name,
          joint.mimic.multiplier * positions.get(joint.mimic.joint) + joint.mimic.offset,
      );
  }
  return positions;
}
