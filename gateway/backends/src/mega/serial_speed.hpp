#pragma once
// A serial line's speed by number (Linux termios2, BOTHER). Boost.Asio's baud_rate option only
// takes the POSIX speed constants, and the firmware's 250000 baud is not one of them. Its own
// file: <asm/termbits.h> cannot share a translation unit with <termios.h> (Asio's).

#include <string>

namespace braccio::gateway {

/// Sets input and output speed of the open tty `fd`; empty on success, else the reason.
std::string set_serial_speed(int fd, unsigned baud);

}  // namespace braccio::gateway
