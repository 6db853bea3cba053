// silodem command line.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <exception>
#include <iostream>
#include <stdexcept>

#include "host/run.hpp"
#include "host/scene.hpp"
#include "kernels/simulation.hpp"

int main(int argc, char** argv) {
  CLI::App app{"silodem: DEM for silo discharge and clogging studies"};
  app.require_subcommand(1);
  app.set_version_flag("--version", SILODEM_VERSION_STRING);

  auto* info = app.add_subcommand("info", "Kokkos version, backends, execution space, threads/devices");

  auto* run = app.add_subcommand("run", "Run a scene");
  std::string scene_path;
  std::vector<std::string> overrides;
  silodem::RunOptions options;
  std::string progress = "text";
  run->add_option("scene", scene_path, "Scene file (TOML)")->required();
  run->add_option("--out", options.out_dir, "Output directory")->capture_default_str();
  run->add_option("--set", overrides, "Override a scene key: table.key=value (repeatable)");
  run->add_flag("--quiet,-q", options.quiet, "No progress output");
  run->add_option("--progress", progress, "Progress format")
      ->check(CLI::IsMember({"text", "json"}))
      ->capture_default_str();

  // Kokkos takes its own flags (--kokkos-num-threads, ...) and leaves the rest.
  silodem::Runtime runtime(argc, argv);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }

  if (*info) {
    std::cout << "silodem " << SILODEM_VERSION_STRING << "\n" << silodem::Runtime::describe();
    return 0;
  }
  options.progress =
      progress == "json" ? silodem::ProgressFormat::json : silodem::ProgressFormat::text;
  try {
    const silodem::Scene scene = silodem::load_scene(scene_path, overrides);
    const silodem::PreparedRun prepared = silodem::prepare_run(scene);
    return silodem::run_particles(prepared, options);
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "silodem: error in %s: %s\n", scene_path.c_str(), e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "silodem: run failed: %s\n", e.what());
    return 1;
  }
}
