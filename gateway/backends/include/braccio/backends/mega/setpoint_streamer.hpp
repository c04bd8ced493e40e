#pragma once
// SetpointStreamer: the Mega backend's setpoint stream, with no clock, no I/O and no threads
// (as fw::HostLink is): it stamps setpoints with the firmware frame each is to play at, keeps
// the stream ahead of the firmware within its queue and the link's window, and tells from the
// firmware's status replies which were played. The caller (the io thread, mega_link.cpp) passes
// "now" in firmware frames, its estimate from the last status, and writes what it returns.
//
// A run's first setpoint is stamped start_lead_frames() ahead (4..20 frames: the round trip,
// the frame clock's uncertainty and the retransmissions the line needs); the rest follow one a
// frame, streamed on up to kMaxLeadFrames ahead. Once the stream falls to within kMinLeadFrames
// of now (the pending queue ran dry), the next setpoint starts a new run.

#include <cstddef>
#include <cstdint>
#include <deque>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "braccio/backends/backend.hpp"
#include "braccio_fw/host_link.h"

namespace braccio::gateway {

class SetpointStreamer {
 public:
  static constexpr double kFrameS = 0.020;              // the firmware's frame (identify checks it)
  static constexpr int kMinStartLeadFrames = 4;         // a run's first: at least 80 ms ahead
  static constexpr int kMaxStartLeadFrames = 20;        // and at most 400 ms, however bad the line
  static constexpr int kMinLeadFrames = 3;              // closer than this: a new run
  static constexpr int kMaxLeadFrames = 25;             // within the firmware's queue (32)
  static constexpr std::size_t kSetpointsPerBlock = 2;  // 2 x at most 24 bytes: a 59-byte payload

  /// The next block to send (HostLink::send): queue_setpoint messages for up to
  /// kSetpointsPerBlock setpoints taken from the front of `pending`, each stamped with its
  /// frame. Empty when nothing is pending, the stream is kMaxLeadFrames ahead of `now_frame`, or
  /// the link's window is full. Call again after sending, until it is empty.
  std::vector<std::vector<std::int32_t>> next_block(std::deque<Setpoint>& pending, double now_frame,
                                                    const fw::HostLink& link);

  struct Progress {
    std::vector<Setpoint> played;  // in order; the last is what the firmware commands now
    std::string dropped;           // the last one the firmware dropped (still queued at its frame)
  };
  /// A status reply: the setpoints stamped up to its frame were played (up to
  /// last_played_frame) or dropped late; either way they are no longer in the firmware.
  Progress on_status(std::uint32_t frame, std::uint32_t last_played_frame);
  /// A setpoint_refused for `frame`: the seq refused, or nothing when it is not one stamped
  /// (one dropped by a hold meanwhile).
  std::optional<std::uint64_t> on_refused(std::uint32_t frame);
  /// Nothing stamped any more (a hold, a lost link, a new connection); the next setpoint starts
  /// a new run.
  void restart();

  /// Stamped and not yet played.
  std::size_t in_firmware() const { return stamped_.size(); }
  /// How far ahead a run's first setpoint is stamped on a link of this health: it must reach the
  /// firmware before its frame begins (a late one is refused). Every lead frame is wall time
  /// added to each job's start.
  static int start_lead_frames(const fw::HostLink::Health& health);

 private:
  bool stamping_ = false;
  std::uint32_t next_stamp_ = 0;
  std::map<std::uint32_t, Setpoint> stamped_;  // by frame, not yet played
};

}  // namespace braccio::gateway
