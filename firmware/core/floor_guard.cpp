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

// Only heights matter to the floor guard, so each link carries just its frame's z row (the
// world z axis seen in the link's axes) and its origin's z: four floats, not a whole pose,
// which keeps the check near 2 ms on the AVR (most of it two sines and cosines a joint).
struct Height {
  float row[3];  // R_WL's z row
  float z;       // the link origin's world z
};

float dot(const float* a, const float* b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

// row R, for the row vector `row` and a row-major 3x3 R.
void row_times(const float* row, const float* R, float* out) {
  for (uint8_t c = 0; c < 3; ++c) out[c] = row[0] * R[c] + row[1] * R[3 + c] + row[2] * R[6 + c];
}

bool is_identity(const float* R) {
  for (uint8_t i = 0; i < 9; ++i) {
    if (R[i] != ((i % 4 == 0) ? 1.0f : 0.0f)) return false;
  }
  return true;
}

// row R(axis, angle) by Rodrigues: c row + s (row x axis) + (1 - c)(row . axis) axis.
void rotate_row(const float* row, const float* axis, float angle, float* out) {
  const float c = cos_f(angle), s = sin_f(angle);
  const float along = (1.0f - c) * dot(row, axis);
  const float cross[3] = {row[1] * axis[2] - row[2] * axis[1], row[2] * axis[0] - row[0] * axis[2],
                          row[0] * axis[1] - row[1] * axis[0]};
  for (uint8_t i = 0; i < 3; ++i) out[i] = c * row[i] + s * cross[i] + along * axis[i];
}

float joint_of_servo(uint8_t servo, int16_t cdeg, int16_t offset_cdeg) {
  return kServoSign[servo] *
         (static_cast<float>(cdeg - offset_cdeg) * 0.01f - kServoZeroDeg[servo]) *
         kServoUnitPerDeg[servo];
}

float lowest_z(const FkShape& shape, const Height& link) {
  float row[3];  // the shape frame's z row
  row_times(link.row, shape.rotation, row);
  const float centre_z = link.z + dot(link.row, shape.origin);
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

FloorClearance floor_clearance(const int16_t* cdeg, const int16_t* offset_cdeg) {
  Height links[kLinkCount];
  links[0].row[0] = links[0].row[1] = 0.0f;  // the root is the world frame
  links[0].row[2] = 1.0f;
  links[0].z = 0.0f;
  for (uint8_t j = 0; j < BRACCIO_FK_JOINT_COUNT; ++j) {
    FkJoint joint;
    flash_read(&joint, &kJoints[j], sizeof joint);
    const Height& parent = links[joint.parent];
    Height& child = links[joint.child];
    const float q =
        joint.source < 0
            ? 0.0f
            : joint.multiplier * joint_of_servo(static_cast<uint8_t>(joint.source),
                                                cdeg[joint.source], offset_cdeg[joint.source]) +
                  joint.offset;
    child.z = parent.z + dot(parent.row, joint.origin);
    float row[3];
    if (is_identity(joint.rotation)) {
      for (uint8_t i = 0; i < 3; ++i) row[i] = parent.row[i];
    } else {
      row_times(parent.row, joint.rotation, row);
    }
    if (joint.type == 1) {
      rotate_row(row, joint.axis, q, child.row);
    } else {
      for (uint8_t i = 0; i < 3; ++i) child.row[i] = row[i];
      if (joint.type == 2) child.z += q * dot(row, joint.axis);
    }
  }
  FloorClearance lowest;
  lowest.link = BRACCIO_FK_GRIPPER_CENTRE_LINK;
  lowest.lowest_z_m = links[BRACCIO_FK_GRIPPER_CENTRE_LINK].z;
  for (uint8_t s = 0; s < BRACCIO_FK_SHAPE_COUNT; ++s) {
    FkShape shape;
    flash_read(&shape, &kShapes[s], sizeof shape);
    const float z = lowest_z(shape, links[shape.link]);
    if (!(z >= lowest.lowest_z_m)) {
      lowest.lowest_z_m = z;
      lowest.link = shape.link;
    }
  }
  return lowest;
}

bool above_floor(const int16_t* cdeg, const int16_t* offset_cdeg, Refusal* refusal) {
  constexpr float kAllowedZ = BRACCIO_FLOOR_TABLE_Z_M + BRACCIO_FLOOR_MARGIN_M;
  const FloorClearance lowest = floor_clearance(cdeg, offset_cdeg);
  if (lowest.lowest_z_m >= kAllowedZ) return true;
  refusal->reason = kRefusedFloorGuard;
  refusal->channel = 0;
  refusal->value = round_to_int(lowest.lowest_z_m * 10000.0f);  // 0.1 mm
  refusal->limit = round_to_int(kAllowedZ * 10000.0f);
  return false;
}

}  // namespace fw
}  // namespace braccio
