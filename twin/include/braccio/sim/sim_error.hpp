#pragma once
// SimError: the twin cannot be built as asked (a model or scene Bullet cannot represent).
// Faults while running are not exceptions: they are reported in the state's health.

#include <stdexcept>

namespace braccio::sim {

class SimError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace braccio::sim
