// The two silo scenes of SPEC §3 as geometry: walls, domain, insertion region, where grains
// fit, and where a re-injected grain may go.
#pragma once

#include <cstdint>
#include <random>
#include <vector>

#include "kernels/system.hpp"

namespace silodem {

enum class SiloKind { quasi2d, cylindrical };

struct SiloGeometry {
  SiloKind kind = SiloKind::quasi2d;
  double grain_diameter = 0.01;
  double orifice_diameter = 0.03;  // slot width (quasi-2D) or circle diameter (3D)
  double width = 0.402;            // quasi-2D: x extent; 3D: cylinder diameter
  double thickness = 0.011;        // quasi-2D: y extent (gap)
  double height = 0.65;            // floor (z = 0) to lid
  double outlet_depth = 0.05;      // grains re-enter at the top once this far below the floor
  double detector_depth = 0.01;    // crossings are counted this far below the floor
  double fill_bottom = 0.3;        // insertion region: z from here to the top
  double gravity = 9.81;           // magnitude, along -z

  double radius() const { return 0.5 * grain_diameter; }
  // Is a grain centre at (x, y) clear of the side walls?
  bool inside(double x, double y) const;
  // Area of the cross-section available to grain centres.
  double cross_section() const;
  // Most grains that fit below the lid at random close packing: volume fraction 0.64 in 3D,
  // area fraction 0.82 of discs in a gap too thin for two layers.
  long capacity() const;
};

// Walls (side walls, floor with the orifice closed, lid), domain and gravity.
SystemSpec silo_system(const SiloGeometry& g, const Material& grain, const Material& wall);
SiloPlanes silo_planes(const SiloGeometry& g);
double reinjection_height(const SiloGeometry& g);

// Centres for up to `count` new grains in the insertion region, clear of `existing` and of
// each other by a margin, drawn with `rng`.
std::vector<Vec3d> insertion_spots(const SiloGeometry& g, const std::vector<Vec3d>& existing,
                                   int count, std::mt19937_64& rng);

// The nearest free spot to (x, y) at the top of the silo: the same horizontal position if it
// is free, else lower (in quarter diameters, down to 3 d), else shifted sideways (rings of
// half a diameter, up to 5 d). `taken` holds grains already there. Returns false if none.
bool reinjection_spot(const SiloGeometry& g, double x, double y, const std::vector<Vec3d>& taken,
                      Vec3d& spot);

}  // namespace silodem
