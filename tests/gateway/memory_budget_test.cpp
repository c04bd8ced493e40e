// MemoryBudget (memory_budget.hpp): the bytes held for every client together, and who is shed
// past the bound; and OutboundQueue reporting to it.
#include "braccio/server/memory_budget.hpp"

#include <gtest/gtest.h>

#include <memory>
#include <string>
#include <vector>

#include "braccio/server/outbound_queue.hpp"

namespace braccio::gateway {
namespace {

// An account whose shed, as a peer's, drops its output and remembers why.
struct FakePeer {
  explicit FakePeer(MemoryBudget& budget)
      : account(budget.open([this](const v1::Error& e) {
          reasons.push_back(e);
          account->set_output(0);
        })) {}
  std::unique_ptr<MemoryBudget::Account> account;
  std::vector<v1::Error> reasons;
};

TEST(MemoryBudget, UnderTheBoundNobodyIsShed) {
  auto budget = MemoryBudget::make(1000);
  FakePeer a(*budget), b(*budget);
  a.account->set_output(600);
  b.account->set_input(400);
  EXPECT_EQ(budget->total(), 1000u);
  EXPECT_TRUE(a.reasons.empty());
  EXPECT_TRUE(b.reasons.empty());
  a.account->set_output(100);
  EXPECT_EQ(budget->total(), 500u);
}

TEST(MemoryBudget, PastTheBoundTheLargestHoldersAreShedUntilTheRestFits) {
  auto budget = MemoryBudget::make(1000);
  FakePeer reader(*budget), small(*budget), big(*budget), bigger(*budget);
  reader.account->set_output(10);
  small.account->set_output(200);
  big.account->set_output(400);
  bigger.account->set_input(300);
  bigger.account->set_output(200);  // 1110: bigger (500) goes, 610 is left
  ASSERT_EQ(bigger.reasons.size(), 1u);
  EXPECT_EQ(bigger.reasons[0].code(), v1::SLOW_CONSUMER);
  const std::string& m = bigger.reasons[0].message();
  EXPECT_NE(m.find("limits.max_total_pending_bytes (1000)"), std::string::npos) << m;
  EXPECT_NE(m.find("held the most of them (500 bytes"), std::string::npos) << m;
  EXPECT_TRUE(big.reasons.empty());
  EXPECT_TRUE(small.reasons.empty());
  EXPECT_TRUE(reader.reasons.empty());
  EXPECT_EQ(budget->peers_shed(), 1u);
  // Its half-read input stays until it closes, and counts toward nobody's shedding.
  EXPECT_EQ(budget->total(), 910u);
  small.account->set_output(350);  // kept 760 + 300 of the shed one's
  EXPECT_TRUE(big.reasons.empty());
  bigger.account.reset();  // closed
  EXPECT_EQ(budget->total(), 760u);
  big.account->set_output(900);  // kept 1260: big goes, 360 left
  EXPECT_EQ(big.reasons.size(), 1u);
  EXPECT_TRUE(small.reasons.empty());
  EXPECT_TRUE(reader.reasons.empty()) << "the client that reads is never the largest";
}

TEST(MemoryBudget, ShedOnceEvenWhenItGrowsAgain) {
  auto budget = MemoryBudget::make(100);
  FakePeer a(*budget);
  a.account->set_output(150);
  ASSERT_EQ(a.reasons.size(), 1u);
  a.account->set_output(120);  // its Goodbye, say
  EXPECT_EQ(a.reasons.size(), 1u);
}

TEST(MemoryBudget, AnOutboundQueueReportsItsEventsAndWhatIsInFlight) {
  auto budget = MemoryBudget::make(1 << 20);
  FakePeer peer(*budget);
  OutboundQueue q({16, 1 << 20});
  q.set_account(peer.account.get());
  ASSERT_TRUE(q.push(std::make_shared<const std::string>(100, 'x')));
  ASSERT_TRUE(q.push(std::make_shared<const std::string>(50, 'y')));
  EXPECT_EQ(budget->total(), 150u);
  q.set_telemetry(std::make_shared<const std::string>(1000, 't'));
  EXPECT_EQ(budget->total(), 150u) << "the conflated beat is shared and not counted";
  const WireFrame first = q.pop_event();
  q.set_in_flight(first->size());
  EXPECT_EQ(budget->total(), 150u) << "popped but not yet written";
  q.set_in_flight(0);
  EXPECT_EQ(budget->total(), 50u);
  q.push_last(std::make_shared<const std::string>(10, 'g'));
  EXPECT_EQ(budget->total(), 60u);
  q.clear_events();
  EXPECT_EQ(budget->total(), 0u);
}

}  // namespace
}  // namespace braccio::gateway
