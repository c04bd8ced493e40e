#pragma once
// CellTwin: a twin copy of the Mega's cell (the table and the objects its scene says are there),
// for a job's dry run before the real arm moves it (MegaBackend::dry_run, the preflight).
//
// Each dry_run() builds a fresh TwinWorld of the cell, unpaced (as fast as the CPU allows), with
// the arm at rest at request.start (servo degrees, through the URDF's calibration) and the
// request's objects added; it plays one setpoint per servo frame, then settle_frames more, and
// returns one BackendState per frame as the twin backend reports it: commanded and measured
// joints, X_WG, the gripper's opening, the objects with their grasp state, the seq of the
// setpoint played, a refused setpoint in `refusal`.
//
// Added objects (DryRunRequest::objects): each is put resting on the table at its X_WO's x, y
// and yaw (its z is ignored). Its mass and friction, and its size where size_m is zero, are
// those of the cell's first object of its shape, else of the default scene's. One given where
// the cell already has an object of its shape (within 20 mm) is not added twice.
//
// The table: a state is unhealthy (healthy = false, the fault naming the link) when a link of
// the arm touches the table top (its lowest point under 0.5 mm) or is below it. The fingers are
// allowed to touch it, as they may when a pick closes on an object resting on the table, but
// not to press more than 1 mm into it. The links that rest on the table (the URDF's floor guard
// exempt_links: the base and the turntable) are not judged. A setpoint the twin refuses for
// the floor guard (a link would go under the table, as the firmware refuses it too) makes the
// state of its frame unhealthy as well, the fault naming the link.
//
// Clear of the objects: a run whose every pose (the start and each setpoint, by the URDF's
// kinematics) keeps every collision shape of the arm 30 mm or more from every object's bounding
// sphere cannot move one; it is judged without stepping the physics, the arm taken at its
// command (the plan is within the servos' speed, which the twin follows within a frame) and
// checked as the twin checks a command and for the table as above, the objects free where they
// rest. Any other run steps the physics.
//
// Thread-safe: dry_run() is const and shares nothing mutable; the model must outlive the twin.

#include <filesystem>
#include <vector>

#include "braccio/backends/backend.hpp"
#include "braccio/model/arm_model.hpp"
#include "braccio/sim/scene.hpp"

namespace braccio::gateway {

class CellTwin {
 public:
  static constexpr double kTableContactM = 0.0005;    // a link this close to the top touches it
  static constexpr double kFingerPressM = 0.001;      // how far a finger may press into the top
  static constexpr double kSameObjectWithinM = 0.02;  // an added object the cell already has
  static constexpr double kClearOfObjectsM = 0.03;    // a run this far away needs no physics

  /// `cell`: the cell's scene; `templates`: the scene whose objects give an added object's
  /// mass, friction and size where the cell has none of its shape (the default scene).
  CellTwin(const model::ArmModel& model, sim::Scene cell, sim::Scene templates);

  /// The cell's scene, as the backend's config gives it (for messages and scene_objects).
  const sim::Scene& cell() const { return cell_; }

  std::vector<BackendState> dry_run(const DryRunRequest& request) const;

  /// The scene one dry run starts from: the cell plus `objects` as the header says.
  sim::Scene scene_with(const std::vector<SceneObject>& objects) const;

 private:
  bool clear_of_objects(const sim::Scene& scene,
                        const std::vector<model::ServoDegrees>& poses) const;
  std::vector<BackendState> kinematic_run(const sim::Scene& scene,
                                          const DryRunRequest& request) const;
  /// Makes `s` unhealthy, naming the link, if the arm at `q` is on or under the table.
  void judge_table(const model::JointPositions& q, std::vector<Eigen::Isometry3d>& X_WL,
                   BackendState& s) const;

  const model::ArmModel& model_;
  sim::Scene cell_;
  sim::Scene templates_;
  std::vector<int> judged_links_;  // links with shapes, not resting on the table
  std::vector<bool> is_finger_;    // by link index
};

/// The cell a MegaBackendConfig names: cell_scene, else the emulator's scene, else the
/// default scene's table alone (objects none).
sim::Scene cell_scene_of(const std::filesystem::path& cell_scene,
                         const std::filesystem::path& emulator_scene,
                         const std::filesystem::path& default_scene);

}  // namespace braccio::gateway
