#include "host/protocol.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/core.h>

namespace silodem {

const char* state_name(ProtocolState s) {
  switch (s) {
    case ProtocolState::fill:
      return "fill";
    case ProtocolState::settle:
      return "settle";
    case ProtocolState::flow:
      return "flow";
    case ProtocolState::clog:
      return "clog";
    case ProtocolState::perturb:
      return "perturb";
    case ProtocolState::relax:
      return "relax";
    case ProtocolState::done:
      return "done";
  }
  return "?";
}

std::string describe_states(const nlohmann::json& states) {
  std::string out;
  if (!states.is_object()) return out;
  auto add = [&](const char* name) {
    const long n = states.value(name, 0L);
    if (n == 0) return;
    out += (out.empty() ? "" : ", ") + std::string(name) + " " + std::to_string(n);
  };
  for (int s = 0; s < kProtocolStates; ++s) add(state_name(static_cast<ProtocolState>(s)));
  add("blown_up");
  return out;
}

namespace {
long long net(const SiloCounters& c) {
  return c.crossings_down - c.crossings_up;
}
}  // namespace

Protocol::Protocol(const ProtocolParams& params, ProtocolDevice& device)
    : p_(params), dev_(device) {
  wait_steps_ = steps_of(p_.t_wait);
  pert_steps_ = steps_of(p_.t_pert);
  relax_steps_ = steps_of(p_.t_relax);
  check_steps_ = std::max(1L, static_cast<long>(std::floor(p_.check_interval / dev_.timestep())));
  state_start_ = dev_.step();
  next_insert_ = dev_.step();
}

long Protocol::steps_of(double seconds) const {
  return std::max(1L, static_cast<long>(std::ceil(seconds / dev_.timestep() - 1e-9)));
}

void Protocol::advance_to(long target) {
  const long now = dev_.step();
  const long a = p_.align_steps;
  const long t = std::max(target, now + 1);
  dev_.advance((t + a - 1) / a * a - now);
}

long Protocol::counted() const {
  return std::count_if(avalanches_.begin(), avalanches_.end(),
                       [](const Avalanche& a) { return a.counted; });
}

std::array<double, kProtocolStates> Protocol::state_time() const {
  std::array<double, kProtocolStates> t{};
  for (int k = 0; k < kProtocolStates; ++k) t[k] = state_steps_[k] * dev_.timestep();
  // The state in progress, up to now.
  if (state_ != ProtocolState::done)
    t[static_cast<int>(state_)] += (dev_.step() - state_start_) * dev_.timestep();
  return t;
}

void Protocol::enter(ProtocolState s) {
  const long now = dev_.step();
  state_steps_[static_cast<int>(state_)] += now - state_start_;
  state_ = s;
  state_start_ = now;
}

void Protocol::record(long size, long start_step, long clog_step, long detected_step) {
  const double dt = dev_.timestep();
  Avalanche a;
  a.index = static_cast<long>(avalanches_.size());
  a.size = size;
  a.t_start = start_step * dt;
  a.t_clog = clog_step * dt;
  a.duration = a.t_clog - a.t_start;
  a.flow_rate = a.duration > 0 ? a.size / a.duration : 0.0;
  a.counted = a.index > 0 || p_.count_first;
  a.perturbation = pending_;
  pending_ = {};
  avalanches_.push_back(a);
  // The time from the last crossing to the confirmation belongs to CLOG.
  state_steps_[static_cast<int>(state_)] += clog_step - state_start_;
  state_steps_[static_cast<int>(ProtocolState::clog)] += detected_step - clog_step;
  state_start_ = detected_step;
  dev_.on_clog(a);
  if (counted() >= p_.avalanches) {
    state_ = ProtocolState::done;
    return;
  }
  state_ = ProtocolState::perturb;
  dev_.set_perturbation(true);
}

long Protocol::clog_deadline() const {
  return std::max(window_start_, last_activity_) + wait_steps_;
}

SiloCounters Protocol::watch(long limit) {
  const long now = dev_.step();
  advance_to(std::min({now + check_steps_, clog_deadline(), limit}));
  dev_.reinject();
  const SiloCounters c = dev_.counters();
  if (c.last_crossing_step > std::max(window_start_, last_activity_))
    last_activity_ = c.last_crossing_step;
  return c;
}

bool Protocol::clogged_early() {
  if (!(p_.early_clog_kinetic_energy > 0)) return false;
  if (dev_.step() - std::max(window_start_, last_activity_) < check_steps_) return false;
  if (dev_.orifice_kinetic_energy() >= p_.early_clog_kinetic_energy) return false;
  ++early_clogs_;
  return true;
}

void Protocol::open_orifice(double kinetic_energy) {
  settle_end_kinetic_energy_ = kinetic_energy;
  dev_.set_orifice_open(true);
  enter(ProtocolState::flow);
  window_start_ = dev_.step();
  last_activity_ = -1;
  net_base_ = net(dev_.counters());
}

bool Protocol::advance() {
  const double dt = dev_.timestep();
  long now = dev_.step();
  // Once per run (and per resume: the engine comes back with the scene's gravity).
  if (p_.fill_gravity > 0 && !gravity_set_) {
    dev_.set_gravity(state_ == ProtocolState::fill ? p_.fill_gravity : p_.gravity);
    gravity_set_ = true;
  }
  switch (state_) {
    case ProtocolState::fill: {
      const long missing = p_.grain_count - dev_.grain_count();
      if (missing > 0 && now >= next_insert_) {
        dev_.insert(std::min(missing, p_.fill_batch));
        next_insert_ = now + steps_of(p_.fill_interval);
      }
      if (dev_.grain_count() >= p_.grain_count) {
        if (p_.fill_gravity > 0) dev_.set_gravity(p_.gravity);
        enter(ProtocolState::settle);
        return true;
      }
      if ((now - state_start_) * dt > p_.fill_max_time) {
        stop_reason_ = fmt::format(
            "fill: only {} of {} grains found room in the insertion region after "
            "protocol.fill_max_time = {} s; lower scene.grain_count or raise the silo",
            dev_.grain_count(), p_.grain_count, p_.fill_max_time);
        enter(ProtocolState::done);
        throw ProtocolError(stop_reason_);
      }
      advance_to(next_insert_);
      dev_.reinject();
      return true;
    }
    case ProtocolState::settle: {
      advance_to(now + steps_of(p_.settle_check_interval));
      dev_.reinject();
      now = dev_.step();
      const double ke = dev_.kinetic_energy();
      if (ke < p_.settle_kinetic_energy) {
        open_orifice(ke);
      } else if ((now - state_start_) * dt >= p_.settle_max_time) {
        std::string where = dev_.describe_kinetic_energy();
        if (!where.empty() && where.back() == '.') where.pop_back();  // a sentence follows
        const std::string what = fmt::format(
            "the kinetic energy is still {:.3g} J after protocol.settle_max_time = {} s, above "
            "protocol.settle_kinetic_energy = {:.3g} J{}",
            ke, p_.settle_max_time, p_.settle_kinetic_energy, where.empty() ? "" : ": " + where);
        if (p_.settle_open_at_cap) {
          unsettled_ = what;
          open_orifice(ke);
          return true;
        }
        stop_reason_ = fmt::format(
            "settle: {}. Fix: raise protocol.settle_kinetic_energy above what these grains hold, "
            "or protocol.settle_max_time, or open the orifice at the cap with "
            "protocol.settle_timeout = \"open\"; a higher restitution also settles more slowly",
            what);
        enter(ProtocolState::done);
        throw ProtocolError(stop_reason_);
      }
      return true;
    }
    case ProtocolState::flow: {
      const long cap = window_start_ + steps_of(p_.max_avalanche_time);
      const SiloCounters c = watch(cap);
      now = dev_.step();
      if (now >= clog_deadline() || clogged_early()) {
        record(static_cast<long>(net(c) - net_base_), window_start_,
               std::max(window_start_, last_activity_), now);
      } else if (now >= cap) {
        stop_reason_ = fmt::format(
            "flow: no clog within protocol.max_avalanche_time = {} s (avalanche {}, {} grains so "
            "far); this orifice may not clog at all; lower scene.orifice_diameter or raise the cap",
            p_.max_avalanche_time, avalanches_.size(), net(c) - net_base_);
        enter(ProtocolState::done);
      }
      return state_ != ProtocolState::done;
    }
    case ProtocolState::perturb: {
      const long end = state_start_ + pert_steps_;
      advance_to(std::min(now + check_steps_, end));
      dev_.reinject();
      if (dev_.step() >= end) {
        dev_.set_perturbation(false);
        pending_ = dev_.perturbation_record();
        enter(ProtocolState::relax);
        window_start_ = dev_.step();
        last_activity_ = -1;
      }
      return true;
    }
    case ProtocolState::relax: {
      const long end = state_start_ + relax_steps_;
      const SiloCounters c = watch(end);
      now = dev_.step();
      if (now >= clog_deadline() || (now < end && clogged_early())) {
        // Clogged again before counting resumed: the perturbation freed nothing that lasted.
        record(0, window_start_, std::max(window_start_, last_activity_), now);
      } else if (now >= end) {
        enter(ProtocolState::flow);
        window_start_ = now;
        last_activity_ = -1;
        net_base_ = net(c);
      }
      return state_ != ProtocolState::done;
    }
    case ProtocolState::clog:  // instantaneous: record() moves on at once
    case ProtocolState::done:
      return false;
  }
  return false;
}

nlohmann::json Protocol::save() const {
  // A perturbation's record as [overlap, force, rise], or null for none.
  auto record_json = [](const PerturbationRecord& r) {
    return r.measured ? nlohmann::json{r.max_overlap_r, r.max_force_weights, r.mean_rise_m}
                      : nlohmann::json();
  };
  nlohmann::json a = nlohmann::json::array();
  for (const Avalanche& v : avalanches_)
    a.push_back({v.index, v.size, v.t_start, v.t_clog, v.duration, v.flow_rate, v.counted,
                 record_json(v.perturbation)});
  return {{"state", static_cast<int>(state_)},
          {"pending_perturbation", record_json(pending_)},
          {"state_start", state_start_},
          {"window_start", window_start_},
          {"last_activity", last_activity_},
          {"net_base", net_base_},
          {"next_insert", next_insert_},
          {"state_steps", state_steps_},
          {"avalanches", a},
          {"early_clogs", early_clogs_},
          {"unsettled", unsettled_},
          {"settle_end_kinetic_energy", settle_end_kinetic_energy_},
          {"stop_reason", stop_reason_}};
}

void Protocol::restore(const nlohmann::json& j) {
  state_ = static_cast<ProtocolState>(j.at("state").get<int>());
  state_start_ = j.at("state_start");
  window_start_ = j.at("window_start");
  last_activity_ = j.at("last_activity");
  net_base_ = j.at("net_base");
  next_insert_ = j.at("next_insert");
  state_steps_ = j.at("state_steps");
  stop_reason_ = j.at("stop_reason");
  early_clogs_ = j.value("early_clogs", 0L);
  unsettled_ = j.value("unsettled", std::string());
  // A checkpoint from before the key was past its settle only by settling: energy unknown.
  settle_end_kinetic_energy_ = j.value(
      "settle_end_kinetic_energy",
      static_cast<int>(state_) > static_cast<int>(ProtocolState::settle) ? std::nan("") : -1.0);
  gravity_set_ = false;
  // Checkpoints from before the records: none.
  auto record_of = [](const nlohmann::json& r) {
    PerturbationRecord out;
    if (!r.is_array()) return out;
    // NaN (a region that held no grain has no mean rise) is written as null.
    auto number = [&](int k) { return r.at(k).is_null() ? std::nan("") : r.at(k).get<double>(); };
    out.measured = true;
    out.max_overlap_r = number(0);
    out.max_force_weights = number(1);
    out.mean_rise_m = number(2);
    return out;
  };
  pending_ = record_of(j.value("pending_perturbation", nlohmann::json()));
  avalanches_.clear();
  for (const auto& v : j.at("avalanches")) {
    Avalanche a;
    a.index = v[0];
    a.size = v[1];
    a.t_start = v[2];
    a.t_clog = v[3];
    a.duration = v[4];
    a.flow_rate = v[5];
    a.counted = v[6];
    if (v.size() > 7) a.perturbation = record_of(v[7]);
    avalanches_.push_back(a);
  }
}

SampleStatistics sample_statistics(const std::vector<double>& x) {
  SampleStatistics s;
  const size_t n = x.size();
  if (n == 0) return {std::nan(""), std::nan(""), std::nan("")};  // no mean either
  double sum = 0;
  for (double a : x) sum += a;
  s.mean = sum / n;
  double ss = 0;
  for (double a : x) ss += (a - s.mean) * (a - s.mean);
  s.std = n > 1 ? std::sqrt(ss / (n - 1)) : std::nan("");
  s.stderr_ = n > 1 ? s.std / std::sqrt(static_cast<double>(n)) : std::nan("");
  return s;
}

std::string mean_with_error(double mean, double stderr_, long n) {
  if (n == 0 || std::isnan(mean)) return "-";
  if (std::isfinite(stderr_)) return fmt::format("{:.4g} +- {:.2g}", mean, stderr_);
  return fmt::format("{:.4g} ({} avalanche{}: no error)", mean, n, n == 1 ? "" : "s");
}

AvalancheStatistics statistics(const std::vector<Avalanche>& all) {
  AvalancheStatistics s;
  std::vector<double> counted;
  double sizes = 0, durations = 0;
  for (const Avalanche& a : all) {
    if (!a.counted) continue;
    counted.push_back(static_cast<double>(a.size));
    if (a.duration > 0) {
      sizes += a.size;
      durations += a.duration;
    }
  }
  s.n = static_cast<long>(counted.size());
  const SampleStatistics x = sample_statistics(counted);
  s.mean = x.mean;
  s.std = x.std;
  s.stderr_ = x.stderr_;
  s.mean_flow_rate = durations > 0 ? sizes / durations : 0.0;
  return s;
}

}  // namespace silodem
