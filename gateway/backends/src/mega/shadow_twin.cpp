#include "braccio/backends/mega/shadow_twin.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>

#include "braccio/backends/twin/twin_backend.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/sim/sim_error.hpp"
#include "braccio/sim/twin_world.hpp"

namespace braccio::gateway {
namespace {

constexpr std::uint32_t kMaxFramesPerStatus = 10;
constexpr std::size_t kMaxQueued = 50;  // a second behind: drop the oldest, never block

}  // namespace

ShadowTwin::ShadowTwin(const model::ArmModel& model, sim::Scene cell)
    : model_(model), cell_(std::move(cell)) {
  for (const sim::ObjectSpec& o : cell_.objects)
    objects_.push_back({o.name, o.X_WO, ObjectGrasp::kFree, true});
  thread_ = std::thread([this] { run(); });
}

ShadowTwin::~ShadowTwin() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void ShadowTwin::follow(std::uint32_t connection, std::uint32_t frame,
                        const model::ServoDegrees& commanded) {
  {
    std::lock_guard lock(mutex_);
    if (queue_.size() >= kMaxQueued) queue_.pop_front();
    queue_.push_back({connection, frame, commanded});
  }
  wake_.notify_one();
}

std::vector<ObjectReport> ShadowTwin::objects() const {
  std::lock_guard lock(mutex_);
  return objects_;
}

std::int64_t ShadowTwin::frames_stepped() const {
  std::lock_guard lock(mutex_);
  return frames_stepped_;
}

void ShadowTwin::run() {
  for (;;) {
    Played p;
    {
      std::unique_lock lock(mutex_);
      wake_.wait(lock, [this] { return stop_ || !queue_.empty(); });
      if (stop_) return;
      p = queue_.front();
      queue_.pop_front();
    }
    try {
      step(p);
    } catch (const sim::SimError& e) {
      spdlog::warn("mega: the shadow twin cannot follow the firmware ({}); it starts again",
                   e.what());
      world_.reset();
    }
  }
}

void ShadowTwin::step(const Played& p) {
  const auto q = model::servo_to_joints(model_, p.commanded);
  if (!q) return;  // the firmware plays only poses in range: never here
  std::uint32_t frames = 1;
  if (!world_ || p.connection != connection_) {
    // A new connection: start from the firmware's pose, the objects where they were last seen.
    sim::Scene scene = cell_;
    if (world_) {
      const std::vector<ObjectReport> last = objects();
      for (std::size_t i = 0; i < scene.objects.size() && i < last.size(); ++i) {
        const Eigen::Vector3d at = last[i].X_WO.translation();
        scene.objects[i].X_WO.translation() =
            Eigen::Vector3d(at.x(), at.y(), scene.objects[i].half_height());
      }
    }
    world_.reset();
    world_ = std::make_unique<sim::TwinWorld>(model_, scene, *q);
    world_->set_pacing(sim::Pacing::kAsFastAsPossible);
    connection_ = p.connection;
  } else {
    frames = std::clamp<std::uint32_t>(p.frame - last_frame_, 0, kMaxFramesPerStatus);
  }
  last_frame_ = p.frame;
  if (frames == 0) return;
  (void)world_->command_servo(p.commanded);  // refused (the floor guard): the arm holds
  for (std::uint32_t i = 0; i < frames; ++i) world_->advance_frame();
  std::vector<ObjectReport> now;
  for (const sim::ObjectState& o : world_->state().objects)
    now.push_back({o.name, o.X_WO, o.grasp, true});
  std::lock_guard lock(mutex_);
  objects_ = std::move(now);
  frames_stepped_ += frames;
}

}  // namespace braccio::gateway
