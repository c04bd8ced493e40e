#include "braccio/server/memory_budget.hpp"

#include <spdlog/spdlog.h>

#include <string>

#include "braccio/api/error.hpp"

namespace braccio::gateway {

std::unique_ptr<MemoryBudget::Account> MemoryBudget::open(
    std::function<void(const v1::Error&)> shed) {
  std::unique_ptr<Account> account(new Account(shared_from_this(), std::move(shed)));
  accounts_.insert(account.get());
  return account;
}

MemoryBudget::Account::~Account() {
  budget_->total_ -= held();
  if (shed_) budget_->shed_held_ -= held();
  budget_->accounts_.erase(this);
}

void MemoryBudget::Account::change(std::size_t& field, std::size_t bytes) {
  const std::size_t before = field;
  field = bytes;
  budget_->total_ = budget_->total_ - before + bytes;
  if (shed_) {
    budget_->shed_held_ = budget_->shed_held_ - before + bytes;
    return;
  }
  if (bytes > before && budget_->kept() > budget_->max_total_) budget_->grew();
}

void MemoryBudget::grew() {
  if (shedding_) return;  // a shed peer's own goodbye lands here
  shedding_ = true;
  while (kept() > max_total_) {
    Account* largest = nullptr;
    for (Account* a : accounts_) {
      if (!a->shed_ && a->held() > 0 && (!largest || a->held() > largest->held())) largest = a;
    }
    if (!largest) break;
    const std::size_t held = largest->held();
    largest->shed_ = true;
    shed_held_ += held;
    ++peers_shed_;
    const v1::Error reason =
        make_error(v1::SLOW_CONSUMER,
                   "the gateway holds " + std::to_string(total_) +
                       " bytes for its clients, more than "
                       "limits.max_total_pending_bytes (" +
                       std::to_string(max_total_) + "), and this client held the most of them (" +
                       std::to_string(held) +
                       " bytes of unread responses and events, or a request half sent): it is "
                       "disconnected; read what the gateway sends, and send each request whole");
    spdlog::warn(
        "memory: {} bytes held for clients, over limits.max_total_pending_bytes ({}): "
        "shedding the client holding the most ({} bytes)",
        total_, max_total_, held);
    largest->on_shed_(reason);
  }
  shedding_ = false;
}

}  // namespace braccio::gateway
