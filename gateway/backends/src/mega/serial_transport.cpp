#include "serial_transport.hpp"

#include <boost/asio/read.hpp>
#include <boost/asio/write.hpp>
#include <boost/system/system_error.hpp>
#include <stdexcept>

#include <termios.h>

#include "serial_speed.hpp"

namespace braccio::gateway {

namespace asio = boost::asio;

SerialTransport::SerialTransport(asio::io_context& io, OnBytes on_bytes, OnError on_error)
    : port_(io), on_bytes_(std::move(on_bytes)), on_error_(std::move(on_error)) {}

void SerialTransport::open(const std::string& device, bool discard_earlier_input) {
  ++generation_;
  try {
    try {
      port_.open(device);
    } catch (const boost::system::system_error& e) {
      const bool has_errno = e.code().category() == boost::system::system_category() ||
                             e.code().category() == boost::system::generic_category();
      throw DeviceOpenError(has_errno ? e.code().value() : 0, e.code().message());
    }
    using base = asio::serial_port_base;
    port_.set_option(base::character_size(8));
    port_.set_option(base::parity(base::parity::none));
    port_.set_option(base::stop_bits(base::stop_bits::one));
    port_.set_option(base::flow_control(base::flow_control::none));
    const std::string speed = set_serial_speed(port_.native_handle(), kBaud);
    if (!speed.empty()) throw std::runtime_error("cannot set 250000 baud: " + speed);
  } catch (...) {
    close();
    throw;
  }
  if (discard_earlier_input) tcflush(port_.native_handle(), TCIFLUSH);
  start_read();
}

void SerialTransport::close() {
  ++generation_;
  boost::system::error_code ec;
  if (port_.is_open()) port_.close(ec);
  write_queue_.clear();
  writing_ = false;
}

void SerialTransport::write(std::vector<std::uint8_t> bytes) {
  if (bytes.empty() || !port_.is_open()) return;
  write_queue_.push_back(std::move(bytes));
  if (!writing_) write_next();
}

void SerialTransport::write_now(const std::vector<std::uint8_t>& bytes) {
  if (bytes.empty() || !port_.is_open()) return;
  boost::system::error_code ec;
  asio::write(port_, asio::buffer(bytes), ec);
}

void SerialTransport::start_read() {
  port_.async_read_some(asio::buffer(rx_), [this, gen = generation_](
                                               const boost::system::error_code& ec, std::size_t n) {
    if (gen != generation_) return;
    if (ec) {
      if (ec != asio::error::operation_aborted) on_error_("reading: " + ec.message());
      return;
    }
    on_bytes_(rx_.data(), n);
    if (gen == generation_) start_read();  // unless those bytes closed the connection
  });
}

void SerialTransport::write_next() {
  writing_ = true;
  asio::async_write(port_, asio::buffer(write_queue_.front()),
                    [this, gen = generation_](const boost::system::error_code& ec, std::size_t) {
                      if (gen != generation_) return;
                      writing_ = false;
                      write_queue_.pop_front();
                      if (ec) {
                        if (ec != asio::error::operation_aborted)
                          on_error_("writing: " + ec.message());
                        return;
                      }
                      if (!write_queue_.empty()) write_next();
                    });
}

}  // namespace braccio::gateway
