#pragma once
// Helpers for tests that speak to a gateway over TCP: a raw socket for frames a well-behaved
// client would never send, and job builders.

#include <sys/socket.h>
#include <sys/time.h>

#include <array>
#include <boost/asio.hpp>
#include <chrono>
#include <optional>
#include <string>
#include <utility>

#include "braccio/api.hpp"
#include "braccio/api/wire_frame.hpp"

namespace braccio::testing {

class RawConnection {
 public:
  explicit RawConnection(std::uint16_t port) : socket_(io_) {
    socket_.connect({boost::asio::ip::make_address("127.0.0.1"), port});
    timeval tv{5, 0};
    setsockopt(socket_.native_handle(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  }
  void send_bytes(const std::string& bytes) {
    boost::asio::write(socket_, boost::asio::buffer(bytes));
  }
  void send(const v1::ClientMessage& m) { send_bytes(gateway::encode_wire_frame(m)); }
  /// The next whole ServerMessage, or empty on close or after 5 s; telemetry is skipped.
  std::optional<v1::ServerMessage> receive() {
    while (true) {
      std::string_view data(pending_);
      auto st = decoder_.next(data);
      pending_ = std::string(data);
      if (st == gateway::WireFrameDecoder::Status::kFrame) {
        v1::ServerMessage m;
        if (!m.ParseFromString(decoder_.body())) return std::nullopt;
        if (m.has_telemetry()) continue;
        return m;
      }
      if (st != gateway::WireFrameDecoder::Status::kNeedMore) return std::nullopt;
      std::array<char, 4096> buf;
      boost::system::error_code ec;
      const std::size_t n = socket_.read_some(boost::asio::buffer(buf), ec);
      if (ec) return std::nullopt;
      pending_.append(buf.data(), n);
    }
  }
  void hello(const std::string& name = "raw") {
    v1::ClientMessage m;
    m.set_request_id(1);
    m.mutable_hello()->set_client_name(name);
    m.mutable_hello()->set_protocol_version(1);
    send(m);
  }

 private:
  boost::asio::io_context io_;
  boost::asio::ip::tcp::socket socket_;
  gateway::WireFrameDecoder decoder_{64u << 20};
  std::string pending_;
};

inline v1::PointMm point(double x, double y, double z) {
  v1::PointMm p;
  p.set_x_mm(x);
  p.set_y_mm(y);
  p.set_z_mm(z);
  return p;
}

inline v1::JobSpec pick_place(v1::PointMm pick, v1::PointMm place, v1::ObjectKind object) {
  v1::JobSpec s;
  *s.mutable_pick_place()->mutable_pick() = pick;
  *s.mutable_pick_place()->mutable_place() = place;
  s.mutable_pick_place()->set_object(object);
  return s;
}

inline v1::JobSpec joint_move(std::array<double, 6> servo_deg, double speed_fraction = 0.0) {
  v1::JobSpec s;
  for (double d : servo_deg) s.mutable_joint_move()->add_servo_deg(d);
  s.mutable_joint_move()->set_speed_fraction(speed_fraction);
  return s;
}

inline v1::JobSpec home(double speed_fraction = 0.0) {
  v1::JobSpec s;
  s.mutable_home()->set_speed_fraction(speed_fraction);
  return s;
}

}  // namespace braccio::testing
