#include "host/motion.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <unordered_map>

#include <fmt/core.h>

namespace silodem {

namespace {
double dot(const Vec3d& a, const Vec3d& b) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
}  // namespace

std::vector<GrainMotion> kinetic_energy_holders(const GrainSnapshot& s,
                                                const std::vector<ContactRecord>& contacts,
                                                double fraction, int at_most) {
  const size_t n = s.id.size();
  std::vector<double> trans(n), rot(n);
  double total = 0;
  for (size_t i = 0; i < n; ++i) {
    const double r = s.radius[i], m = r * r * r;  // density and 4 pi / 3 cancel in shares
    trans[i] = 0.5 * m * dot(s.velocity[i], s.velocity[i]);
    rot[i] = 0.5 * 0.4 * m * r * r * dot(s.angular_velocity[i], s.angular_velocity[i]);
    total += trans[i] + rot[i];
  }
  std::vector<GrainMotion> out;
  if (!(total > 0)) return out;
  std::vector<size_t> order(n);
  std::iota(order.begin(), order.end(), size_t{0});
  std::sort(order.begin(), order.end(),
            [&](size_t a, size_t b) { return trans[a] + rot[a] > trans[b] + rot[b]; });
  std::unordered_map<std::int64_t, size_t> slot;  // grain id -> entry of out
  std::vector<size_t> grain;                      // entry of out -> grain index in s
  double covered = 0;
  for (size_t k = 0; k < n && static_cast<int>(out.size()) < at_most && covered < fraction; ++k) {
    const size_t i = order[k];
    const double e = trans[i] + rot[i];
    GrainMotion g;
    g.id = s.id[i];
    g.share = e / total;
    g.rotational = e > 0 ? rot[i] / e : 0;
    g.spin = std::sqrt(dot(s.angular_velocity[i], s.angular_velocity[i]));
    g.spin_on_contacts = 1;
    covered += g.share;
    slot[g.id] = out.size();
    grain.push_back(i);
    out.push_back(g);
  }
  for (const ContactRecord& c : contacts)
    for (const std::int64_t id : {c.id_a, c.id_b}) {
      const auto it = slot.find(id);
      if (id < 0 || it == slot.end()) continue;
      GrainMotion& g = out[it->second];
      ++g.contacts;
      const Vec3d& omega = s.angular_velocity[grain[it->second]];
      const double cosine = g.spin > 0 ? std::fabs(dot(omega, c.normal)) / g.spin : 0;
      // The worst-aligned contact decides whether the spin slides anywhere.
      g.spin_on_contacts = std::min(g.spin_on_contacts, cosine);
    }
  return out;
}

std::string describe_kinetic_energy(const GrainSnapshot& s,
                                    const std::vector<ContactRecord>& contacts) {
  const std::vector<GrainMotion> held = kinetic_energy_holders(s, contacts);
  if (held.empty()) return "";
  std::string what;
  bool spinning_on_axis = false;
  for (const GrainMotion& g : held) {
    if (!what.empty()) what += "; ";
    what += fmt::format("grain {} ({:.0f} %, {:.0f} % of it spin at {:.3g} rad/s, {} contacts",
                        g.id, 100 * g.share, 100 * g.rotational, g.spin, g.contacts);
    // Every contact normal within ~8 degrees of the spin axis: the contact points lie on it,
    // so nothing slides and friction cannot take the spin.
    if (g.rotational > 0.5 && g.contacts > 0 && g.spin_on_contacts > 0.99) {
      what += ", spinning about the line through them";
      spinning_on_axis = true;
    }
    what += ")";
  }
  std::string msg = "most of it is held by " + what + ".";
  if (spinning_on_axis)
    msg +=
        " A grain whose contacts lie on its spin axis spins on: nothing slides at its "
        "contacts, and the Hertz-Mindlin law has no rolling or twisting resistance to "
        "stop it; such a grain carries no load";
  return msg;
}

}  // namespace silodem
