// Whose turn it is to use the engine in an ensemble: the coordinator, or one member's
// protocol thread. Exactly one of them runs at a time; the others sleep.
#pragma once

#include <condition_variable>
#include <mutex>
#include <vector>

namespace silodem {

class Baton {
 public:
  explicit Baton(int members) : member_wakeup_(static_cast<size_t>(members)) {}

  // Coordinator: member k runs until it gives the turn back (or ends); returns then.
  void hand_to(int k) {
    std::unique_lock<std::mutex> l(m_);
    turn_ = k;
    // One condition per member: a shared one woke every member thread at every turn, and
    // with hundreds of members that herd cost more than the turn's own work (perf/bench_baton).
    member_wakeup_[static_cast<size_t>(k)].notify_one();
    coordinator_wakeup_.wait(l, [&] { return turn_ == kCoordinator; });
  }
  // Member k: gives the turn back to the coordinator and sleeps until its next one.
  void give_back(int k) {
    std::unique_lock<std::mutex> l(m_);
    turn_ = kCoordinator;
    coordinator_wakeup_.notify_one();
    member_wakeup_[static_cast<size_t>(k)].wait(l, [&] { return turn_ == k; });
  }
  // Member k, before its first turn.
  void wait_for(int k) {
    std::unique_lock<std::mutex> l(m_);
    member_wakeup_[static_cast<size_t>(k)].wait(l, [&] { return turn_ == k; });
  }
  // Member k, at its end: the turn goes back for good.
  void done(int) {
    std::unique_lock<std::mutex> l(m_);
    turn_ = kCoordinator;
    coordinator_wakeup_.notify_one();
  }

 private:
  static constexpr int kCoordinator = -1;
  std::mutex m_;
  std::vector<std::condition_variable> member_wakeup_;
  std::condition_variable coordinator_wakeup_;
  int turn_ = kCoordinator;
};

}  // namespace silodem
