#pragma once
// ShadowTwin: a twin of the Mega's cell that follows what the firmware PLAYED, frame by frame,
// so that a blind arm's telemetry says where its objects should be and whether the gripper
// should hold one (MegaBackend, config shadow: true, when no physics is behind the firmware).
//
// The cell: backend.mega.cell_scene, or the default scene's table and objects when none is given
// (unlike the preflight, whose job brings its own object: a shadow has no job to ask).
//
// follow() takes the firmware's commanded pose of a servo frame (its status) and returns at
// once: the physics runs on the shadow's own thread, fed by a queue, so the serial io thread
// never waits for it. Each followed frame is one servo frame of physics with that pose as the
// servos' command (a status that skipped frames steps as many, up to 10); so the prediction a
// state carries (objects()) may be that of a frame or two before. The queue holds 50 statuses
// (a second of them): when it is full, follow() drops the OLDEST queued status for the new one,
// never the new one, as the newest pose is what the shadow must reach (the frames dropped are
// then stepped at the next pose kept, up to 10). Nothing followed, nothing moves: after a hold
// or a lost link the shadow holds as the firmware does. A pose of a new connection (after the
// link was lost and found again) starts a fresh world at that pose, the objects resting where
// the shadow last saw them (a held one put down under the gripper).
//
// Thread-safe: follow() and objects() from any thread. The destructor stops the thread once the
// status it is stepping is done (what is still queued is dropped) and joins it. The model must
// outlive the twin.

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "braccio/backends/backend.hpp"
#include "braccio/model/arm_model.hpp"
#include "braccio/sim/scene.hpp"

namespace braccio::sim {
class TwinWorld;
}

namespace braccio::gateway {

class ShadowTwin {
 public:
  ShadowTwin(const model::ArmModel& model, sim::Scene cell);
  ~ShadowTwin();
  ShadowTwin(const ShadowTwin&) = delete;
  ShadowTwin& operator=(const ShadowTwin&) = delete;

  /// The firmware's commanded pose at its frame `frame` of connection `connection`.
  void follow(std::uint32_t connection, std::uint32_t frame, const model::ServoDegrees& commanded);
  /// The latest prediction: every object of the cell, predicted = true.
  std::vector<ObjectReport> objects() const;
  /// The cell's objects as it starts (for Welcome).
  const sim::Scene& cell() const { return cell_; }
  /// Servo frames stepped since the start (for tests).
  std::int64_t frames_stepped() const;

 private:
  struct Played {
    std::uint32_t connection = 0;
    std::uint32_t frame = 0;
    model::ServoDegrees commanded{};
  };
  void run();
  void step(const Played& p);

  const model::ArmModel& model_;
  const sim::Scene cell_;
  // Only the shadow's thread touches these.
  std::unique_ptr<sim::TwinWorld> world_;
  std::uint32_t connection_ = 0;
  std::uint32_t last_frame_ = 0;

  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::deque<Played> queue_;
  std::vector<ObjectReport> objects_;
  std::int64_t frames_stepped_ = 0;
  bool stop_ = false;
  std::thread thread_;  // last: started after everything above
};

}  // namespace braccio::gateway
