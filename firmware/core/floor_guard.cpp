// The floor guard on the MCU: the URDF chain's forward kinematics in float, from the tables
// generated at build time, and the lowest point of every guarded shape, as twin/model's
// check_floor computes it (the gateway enforces the same limit first).

#include <math.h>

#include "braccio_fw/flash.h"
#include "braccio_fw/safety.h"

namespace braccio {
namespace fw {
namespace {

struct FkJoint {
  uint8_t type;  // 0 fixed, 1 revolute, 2 prismatic
  int8_t parent;
  int8_t child;
  int8_t source;  // servo index, -1 for none
  float multiplier;
  float offset;
  float origin[3];
  float rotation[9];  // row-major
  float axis[3];
};

struct FkShape {
  uint8_t link;
  uint8_t kind;  // 0 box, 1 cylinder, 2 sphere
  float origin[3];
  float rotation[9];
  float dims[3];  // box half extents | cylinder radius, half length | sphere radius
};

const FkJoint kJoints[BRACCIO_FK_JOINT_COUNT] BRACCIO_FW_FLASH = BRACCIO_FK_JOINTS;
const FkShape kShapes[BRACCIO_FK_SHAPE_COUNT] BRACCIO_FW_FLASH = BRACCIO_FK_SHAPES;
constexpr uint8_t kLinkCount = BRACCIO_FK_LINK_COUNT;

// avr-libc's float functions are its double ones (double is 32 bits there) under float names;
// these wrappers keep the types explicit on both builds.
#if defined(__AVR__)
inline float sin_f(float x) { return static_cast<float>(sin(static_cast<double>(x))); }
inline float cos_f(float x) { return static_cast<float>(cos(static_cast<double>(x))); }
inline float sqrt_f(float x) { return static_cast<float>(sqrt(static_cast<double>(x))); }
#else
inline float sin_f(float x) { return sinf(x); }
inline float cos_f(float x) { return cosf(x); }
inline float sqrt_f(float x) { return sqrtf(x); }
#endif
inline float abs_f(float x) { return x < 0.0f ? -x : x; }
inline int32_t round_to_int(float x) {
  return static_cast<int32_t>(x < 0.0f ? x - 0.5f : x + 0.5f);
}

struct Pose {
  float R[9];
  float t[3];
};

void multiply(const float* a, const float* b, float* out) {  // out = a b, 3x3 row-major
  for (uint8_t r = 0; r < 3; ++r) {
    for (uint8_t c = 0; c < 3; ++c) {
      out[r * 3 + c] = a[r * 3] * b[c] + a[r * 3 + 1] * b[3 + c] + a[r * 3 + 2] * b[6 + c];
    }
  }
}

void rotate(const float* R, const float* v, float* out) {
  for (uint8_t r = 0; r < 3; ++r)
    out[r] = R[r * 3] * v[0] + R[r * 3 + 1] * v[1] + R[r * 3 + 2] * v[2];
}

// Rotation by `angle` about the unit `axis` (Rodrigues).
void axis_angle(const float* axis, float angle, float* R) {
  const float c = cos_f(angle), s = sin_f(angle), k = 1.0f - c;
  const float x = axis[0], y = axis[1], z = axis[2];
  R[0] = c + k * x * x;
  R[1] = k * x * y - s * z;
  R[2] = k * x * z + s * y;
  R[3] = k * x * y + s * z;
  R[4] = c + k * y * y;
  R[5] = k * y * z - s * x;
  R[6] = k * x * z - s * y;
  R[7] = k * y * z + s * x;
  R[8] = c + k * z * z;
}

float joint_of_servo(uint8_t servo, int16_t cdeg) {
  return kServoSign[servo] * (static_cast<float>(cdeg) * 0.01f - kServoZeroDeg[servo]) *
         kServoUnitPerDeg[servo];
}

float lowest_z(const FkShape& shape, const Pose& link) {
  // Only the world z row of the shape's rotation and its centre's z matter.
  float row[3];
  for (uint8_t c = 0; c < 3; ++c) {
    row[c] = link.R[6] * shape.rotation[c] + link.R[7] * shape.rotation[3 + c] +
             link.R[8] * shape.rotation[6 + c];
  }
  const float centre_z = link.t[2] + link.R[6] * shape.origin[0] + link.R[7] * shape.origin[1] +
                         link.R[8] * shape.origin[2];
  switch (shape.kind) {
    case 0:
      return centre_z - (abs_f(row[0]) * shape.dims[0] + abs_f(row[1]) * shape.dims[1] +
                         abs_f(row[2]) * shape.dims[2]);
    case 1: {
      const float axis_z = abs_f(row[2]);
      const float across_sq = 1.0f - axis_z * axis_z;
      const float across = across_sq > 0.0f ? sqrt_f(across_sq) : 0.0f;
      return centre_z - axis_z * shape.dims[1] - across * shape.dims[0];
    }
    default:
      return centre_z - shape.dims[0];
  }
}

}  // namespace

FloorClearance floor_clearance(const int16_t* cdeg) {
  Pose poses[kLinkCount];
  for (uint8_t i = 0; i < 9; ++i) poses[0].R[i] = (i % 4 == 0) ? 1.0f : 0.0f;
  poses[0].t[0] = poses[0].t[1] = poses[0].t[2] = 0.0f;
  for (uint8_t j = 0; j < BRACCIO_FK_JOINT_COUNT; ++j) {
    FkJoint joint;
    flash_read(&joint, &kJoints[j], sizeof joint);
    const Pose& parent = poses[joint.parent];
    Pose& child = poses[joint.child];
    const float q = joint.source < 0
                        ? 0.0f
                        : joint.multiplier * joint_of_servo(static_cast<uint8_t>(joint.source),
                                                            cdeg[joint.source]) +
                              joint.offset;
    float origin_world[3];
    rotate(parent.R, joint.origin, origin_world);
    float R_joint[9];
    multiply(parent.R, joint.rotation, R_joint);
    for (uint8_t i = 0; i < 3; ++i) child.t[i] = parent.t[i] + origin_world[i];
    if (joint.type == 1) {
      float motion[9];
      axis_angle(joint.axis, q, motion);
      multiply(R_joint, motion, child.R);
    } else {
      for (uint8_t i = 0; i < 9; ++i) child.R[i] = R_joint[i];
      if (joint.type == 2) {
        float slide[3];
        const float along[3] = {joint.axis[0] * q, joint.axis[1] * q, joint.axis[2] * q};
        rotate(R_joint, along, slide);
        for (uint8_t i = 0; i < 3; ++i) child.t[i] += slide[i];
      }
    }
  }
  FloorClearance lowest;
  lowest.link = BRACCIO_FK_GRIPPER_CENTRE_LINK;
  lowest.lowest_z_m = poses[BRACCIO_FK_GRIPPER_CENTRE_LINK].t[2];
  for (uint8_t s = 0; s < BRACCIO_FK_SHAPE_COUNT; ++s) {
    FkShape shape;
    flash_read(&shape, &kShapes[s], sizeof shape);
    const float z = lowest_z(shape, poses[shape.link]);
    if (!(z >= lowest.lowest_z_m)) {
      lowest.lowest_z_m = z;
      lowest.link = shape.link;
    }
  }
  return lowest;
}

bool above_floor(const int16_t* cdeg, Refusal* refusal) {
  constexpr float kAllowedZ = BRACCIO_FLOOR_TABLE_Z_M + BRACCIO_FLOOR_MARGIN_M;
  const FloorClearance lowest = floor_clearance(cdeg);
  if (lowest.lowest_z_m >= kAllowedZ) return true;
  refusal->reason = kRefusedFloorGuard;
  refusal->channel = 0;
  refusal->value = round_to_int(lowest.lowest_z_m * 10000.0f);  // 0.1 mm
  refusal->limit = round_to_int(kAllowedZ * 10000.0f);
  return false;
}

}  // namespace fw
}  // namespace braccio
