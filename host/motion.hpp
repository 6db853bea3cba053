// Where the kinetic energy of a pile sits, in words: for the error of a settle that never
// ends (a few grains spinning on while the pile is at rest).
#pragma once

#include <string>
#include <vector>

#include "kernels/system.hpp"

namespace silodem {

struct GrainMotion {
  std::int64_t id = 0;
  double share = 0;       // of the total kinetic energy
  double rotational = 0;  // share of this grain's own kinetic energy that is spin
  double spin = 0;        // |omega|, rad/s
  int contacts = 0;
  double spin_on_contacts = 0;  // smallest |cos| between the spin axis and a contact normal
};

// The grains holding most of the kinetic energy (uniform density assumed: shares only), most
// first, until `fraction` of it is accounted for or `at_most` grains are named.
std::vector<GrainMotion> kinetic_energy_holders(const GrainSnapshot& s,
                                                const std::vector<ContactRecord>& contacts,
                                                double fraction = 0.9, int at_most = 5);

// One sentence on those grains and what holds them, for an error message; empty if none.
std::string describe_kinetic_energy(const GrainSnapshot& s,
                                    const std::vector<ContactRecord>& contacts);

}  // namespace silodem
