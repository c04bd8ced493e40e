#pragma once
// SerialTransport: the bytes of the Mega's link on a serial device or the emulator's pty: open
// at 250000 baud 8N1 (firmware/PROTOCOL.md), one read always pending, writes queued one at a
// time. It knows nothing of blocks or messages. Every call and callback is on the io_context's
// one thread; a callback of a connection closed meanwhile is never made.

#include <array>
#include <boost/asio/io_context.hpp>
#include <boost/asio/serial_port.hpp>
#include <cstdint>
#include <deque>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

namespace braccio::gateway {

/// The device could not be opened at all (before any setting): `error` is the open's errno.
struct DeviceOpenError : std::runtime_error {
  DeviceOpenError(int error_number, const std::string& what)
      : std::runtime_error(what), error(error_number) {}
  int error;
};

class SerialTransport {
 public:
  static constexpr unsigned kBaud = 250000;  // firmware/PROTOCOL.md: exact at 16 MHz

  using OnBytes = std::function<void(const std::uint8_t* data, std::size_t length)>;
  /// A read or write failed ("reading: ...", "writing: ..."); the connection is unusable.
  using OnError = std::function<void(const std::string& what)>;

  SerialTransport(boost::asio::io_context& io, OnBytes on_bytes, OnError on_error);

  /// Opens `device` and starts reading; with `discard_earlier_input`, what the device received
  /// before the open is dropped (a board's bytes for an earlier host). Throws DeviceOpenError
  /// when the device cannot be opened, std::exception when it cannot be set up.
  void open(const std::string& device, bool discard_earlier_input);
  void close();
  bool is_open() const { return port_.is_open(); }
  /// Queues bytes to write after those before them; nothing when closed.
  void write(std::vector<std::uint8_t> bytes);
  /// Writes at once, waiting (the last bytes before the port closes at stop).
  void write_now(const std::vector<std::uint8_t>& bytes);

 private:
  void start_read();
  void write_next();

  boost::asio::serial_port port_;
  OnBytes on_bytes_;
  OnError on_error_;
  std::array<std::uint8_t, 256> rx_{};
  std::deque<std::vector<std::uint8_t>> write_queue_;
  bool writing_ = false;
  std::uint64_t generation_ = 0;  // handlers of a closed connection find it changed
};

}  // namespace braccio::gateway
