#include "braccio/server/outbound_queue.hpp"

#include <string>

#include "braccio/api/error.hpp"

namespace braccio::gateway {

bool OutboundQueue::push(WireFrame frame) {
  if (events_.size() >= bounds_.max_events || event_bytes_ + frame->size() > bounds_.max_bytes)
    return false;
  event_bytes_ += frame->size();
  events_.push_back(std::move(frame));
  report();
  return true;
}

void OutboundQueue::clear_events() {
  events_.clear();
  event_bytes_ = 0;
  report();
}

void OutboundQueue::push_last(WireFrame frame) {
  event_bytes_ += frame->size();
  events_.push_back(std::move(frame));
  telemetry_.reset();
  report();
}

WireFrame OutboundQueue::pop_event() {
  WireFrame next = std::move(events_.front());
  events_.pop_front();
  event_bytes_ -= next->size();
  report();
  return next;
}

WireFrame OutboundQueue::pop_telemetry() {
  WireFrame next = std::move(telemetry_);
  telemetry_.reset();
  return next;
}

v1::Error OutboundQueue::slow_consumer_error() const {
  return make_error(v1::SLOW_CONSUMER,
                    "this client fell " + std::to_string(bounds_.max_events) + " messages or " +
                        std::to_string(bounds_.max_bytes) +
                        " bytes behind on responses and job events and is disconnected: "
                        "read faster, or subscribe at a lower rate");
}

}  // namespace braccio::gateway
