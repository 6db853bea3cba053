// silodem command line.
#include <hdf5.h>
#include <CLI/CLI.hpp>

#include <cmath>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iostream>

#include <fmt/core.h>
#include <set>
#include <sstream>
#include <stdexcept>

#include "host/analysis_cli.hpp"
#include "host/ensemble.hpp"
#include "host/output.hpp"
#include "host/run.hpp"
#include "host/scene.hpp"
#include "host/shipped_files.hpp"
#include "host/silo_device.hpp"
#include "host/silo_run.hpp"
#include "host/sweep.hpp"
#include "kernels/simulation.hpp"
#include "host/accuracy.hpp"

namespace silodem {
extern const char* const kDefaultSceneToml;
}

namespace {

// A repeatable option that takes one value per occurrence: CLI11 would otherwise let `--set`
// take every word up to the next flag, a scene file after it included.
CLI::Option* one_value_each(CLI::Option* o) {
  return o->expected(1)->allow_extra_args(false)->multi_option_policy(
      CLI::MultiOptionPolicy::TakeAll);
}

// CLI11's number checks print their bound as DBL_MAX in full and let NaN through.
CLI::Validator finite_number(bool zero_allowed) {
  return CLI::Validator(
      [zero_allowed](std::string& text) -> std::string {
        const std::string wanted = zero_allowed ? "a finite number >= 0" : "a finite number > 0";
        double x = 0;
        try {
          size_t used = 0;
          x = std::stod(text, &used);
          if (used != text.size()) return "must be " + wanted + ", not '" + text + "'";
        } catch (const std::exception&) {
          return "must be " + wanted + ", not '" + text + "'";
        }
        if (!std::isfinite(x) || x < 0 || (x == 0 && !zero_allowed))
          return "must be " + wanted + ", not " + text;
        return "";
      },
      zero_allowed ? "NUMBER >= 0" : "NUMBER > 0");
}

}  // namespace

int main(int argc, char** argv) {
  // Every HDF5 file is closed where it is written, even when a write fails. A file whose close
  // failed (a full disk) stays registered, and HDF5's exit handler then crashes on it
  // (1.10): without that handler a failed run exits with its own status.
  H5dont_atexit();
  CLI::App app{"silodem: DEM for silo discharge and clogging studies"};
  app.require_subcommand(1);
  app.set_version_flag("--version", SILODEM_VERSION_STRING);

  auto* info =
      app.add_subcommand("info", "Kokkos version, backends, execution space, threads/devices");

  silodem::SiloRunOptions options;
  options.base.out_dir = "";
  std::string progress = "text";
  auto common = [&](CLI::App* c) {
    c->add_flag("--quiet,-q", options.base.quiet, "No progress output");
    c->add_option("--progress", progress, "Progress format")
        ->check(CLI::IsMember({"text", "json"}))
        ->capture_default_str();
    c->add_flag("--profile", options.base.profile,
                "Time every kernel (fenced, so a little slower) and print the table at the end");
    c->add_option("--checkpoint-every", options.checkpoint_every,
                  "Silo runs: wall seconds between checkpoints (0: only on SIGINT/SIGTERM)")
        ->check(finite_number(true))
        ->capture_default_str();
    c->add_option(
         "--stop-after-steps", options.stop_after_steps,
         "Silo runs: checkpoint and stop once this many steps are done (for testing restart)")
        ->check(finite_number(true));
  };

  auto* run = app.add_subcommand(
      "run", "Run a scene; with no scene, the quasi-2D reference silo with 5 avalanches");
  std::string scene_path;
  std::vector<std::string> overrides;
  run->add_option("scene", scene_path, "Scene file (TOML)");
  run->add_option("--out", options.base.out_dir, "Output directory (default: silodem-out)");
  one_value_each(run->add_option("--set", overrides,
                                 "Override a scene key: table.key=value (repeatable); with "
                                 "--replicas, a list [v1, v2, ...] gives each replica its value"));
  int replicas = 0;
  run->add_option("--replicas", replicas,
                  "Silo scenes: run N independent silos as one ensemble on the device, each with "
                  "seed + k (unless protocol.seed is a list) and its outputs in DIR/replica_KKK")
      ->check(CLI::Range(1, 1 << 20));
  bool overwrite = false;
  run->add_flag("--overwrite", overwrite,
                "Replace an earlier run in the output directory (otherwise refused: a finished "
                "run, or one to continue with silodem resume)");
  common(run);

  auto* accuracy = app.add_subcommand(
      "accuracy",
      "Run time against error over time steps and skins, for a scene's grains (default: the "
      "quasi-2D reference silo); writes accuracy.csv, recommended.json and accuracy.png");
  std::string accuracy_scene, accuracy_out = "silodem-accuracy";
  bool accuracy_quick = false;
  accuracy->add_option("scene", accuracy_scene,
                       "Scene file (TOML) whose materials and gravity to use");
  accuracy->add_option("--out", accuracy_out, "Output directory")->capture_default_str();
  accuracy->add_flag("--quick", accuracy_quick,
                     "Four steps and one skin (a few minutes on 2 cores)");
  one_value_each(accuracy->add_option("--set", overrides,
                                      "Override a scene key: table.key=value (repeatable)"));
  accuracy->add_flag("--quiet,-q", options.base.quiet, "No progress output");

  auto* sweep = app.add_subcommand(
      "sweep",
      "Run a parameter sweep over a silo scene (resumable: rerun the same command); writes "
      "DIR/points.csv and DIR/sweep.h5");
  std::string sweep_file;
  silodem::SweepOptions sweep_options;
  sweep_options.out_dir = "silodem-sweep";
  sweep->add_option("sweep", sweep_file, "Sweep file (TOML)")->required();
  sweep->add_option("--out", sweep_options.out_dir, "Output directory")->capture_default_str();
  sweep->add_option("--jobs,-j", sweep_options.jobs, "Runs at a time")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  sweep
      ->add_option("--threads", sweep_options.threads_per_job,
                   "OpenMP threads per run (default: cores / jobs)")
      ->check(CLI::Range(1, 4096));
  sweep
      ->add_option("--checkpoint-every", sweep_options.checkpoint_every,
                   "Wall seconds between the checkpoints of each run")
      ->check(finite_number(false))
      ->capture_default_str();
  one_value_each(
      sweep->add_option("--set", overrides, "Override a key of every point: table.key=value"));
  sweep
      ->add_option("--ensemble", sweep_options.ensemble,
                   "Run up to N runs together as one ensemble per child process (one set "
                   "of device arrays: for a GPU; use with --jobs 1)")
      ->check(CLI::Range(1, 1 << 20));
  sweep
      ->add_option("--progress-every", sweep_options.progress_every,
                   "Wall seconds between the progress lines of a running ensemble")
      ->check(finite_number(false))
      ->capture_default_str();
  sweep->add_flag("--quiet,-q", sweep_options.quiet, "No progress output");
  bool sweep_dry = false;
  sweep->add_flag("--dry-run", sweep_dry,
                  "Check the sweep file and every point's scene, list the points, run nothing");

  auto* fit = app.add_subcommand(
      "fit",
      "Fit ln(<s>+1) = A (pi2-1)^alpha + B sqrt(pi3) to a points table (weighted least squares)");
  silodem::FitOptions fit_options;
  fit->add_option("points", fit_options.points_csv,
                  "CSV with columns pi2, pi3, mean_avalanche, stderr_avalanche (a sweep's "
                  "points.csv)")
      ->required();
  fit->add_option("--dim", fit_options.dim,
                  "2: quasi-2D (alpha = 2); 3: 3D (alpha = 3); default: the table's dim column "
                  "(a sweep's points.csv), else 2")
      ->capture_default_str();
  fit->add_option("--alpha", fit_options.alpha, "Use this exponent instead of the dimension's")
      ->check(finite_number(false));
  fit->add_flag("--free-alpha", fit_options.free_alpha,
                "Fit the exponent too (starting from the dimension's), to test the law");
  fit->add_flag("--json", fit_options.json,
                "Print {A, A_err, B, B_err, cov_AB, alpha, chi2_per_dof, n_points, residuals, "
                "points_left_out}");

  auto* plot = app.add_subcommand(
      "plot",
      "Figures of a sweep DIR into DIR/plots (scaling law with its fit, avalanche-size "
      "distributions, discharge rate, a clogging arch), or of one silo run's DIR");
  std::string plot_dir;
  int plot_dim = 2;
  plot->add_option("dir", plot_dir,
                   "Output directory of silodem sweep, or of one silo run (its distribution)")
      ->required();
  plot->add_option("--dim", plot_dim,
                   "2: quasi-2D (alpha = 2); 3: 3D (alpha = 3); default: points.csv's dim "
                   "column, else 2")
      ->capture_default_str();

  auto* convert = app.add_subcommand(
      "convert-jn",
      "Convert a clogging probability J(N) to <s> (constant passing probability, SPEC 5)");
  silodem::ConvertJnOptions jn;
  convert->add_option("--J", jn.J, "Probability of a clog before N grains have passed, in (0, 1]");
  convert->add_option("--N", jn.N, "Number of grains");
  convert->add_option("--J-err", jn.J_err, "Standard error of J (propagated to first order)");
  convert->add_option("--csv", jn.csv,
                      "CSV with columns J, N and optionally J_err; prints it with "
                      "mean_avalanche, mean_avalanche_err added");
  convert->add_flag("--json", jn.json, "Print {mean_avalanche, mean_avalanche_err}");

  auto* ensemble = app.add_subcommand(
      "ensemble",
      "Run the silo scenes DIR/scene.toml of several run directories as one ensemble, each "
      "replica's outputs in its own DIR (what silodem sweep --ensemble starts)");
  std::vector<std::string> ensemble_dirs;
  ensemble->add_option("dirs", ensemble_dirs, "Run directories, each with a scene.toml")
      ->required()
      ->check(CLI::ExistingDirectory);
  common(ensemble);

  auto* resume =
      app.add_subcommand("resume", "Continue an interrupted silo run from DIR/checkpoint.h5");
  std::string resume_dir;
  resume->add_option("dir", resume_dir, "Output directory of the run")->required();
  common(resume);

  // MPI first (only under an MPI launcher, for `sweep`), then Kokkos, which takes its own
  // flags (--kokkos-num-threads, ...) and leaves the rest.
  // Only the sweep driver joins MPI: its runs are child processes that inherit the launcher's
  // environment and must not.
  silodem::SweepRanks ranks(argc, argv, argc > 1 && std::string(argv[1]) == "sweep");
  silodem::Runtime runtime(argc, argv);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help and --version exit 0; every other parse error is bad input, status 2 (README).
    return app.exit(e) == 0 ? 0 : 2;
  }

  if (*info) {
    std::string shipped;
    try {
      shipped = silodem::shipped_dir();
    } catch (const std::exception& e) {
      shipped = std::string("not found: ") + e.what();
    }
    std::cout << "silodem " << SILODEM_VERSION_STRING << "\n"
              << "Kokkos build: " << SILODEM_KOKKOS_ORIGIN << "\n"
              << "shipped files: " << shipped << "\n"
              << silodem::Runtime::describe();
    return 0;
  }
  options.base.progress =
      progress == "json" ? silodem::ProgressFormat::json : silodem::ProgressFormat::text;
  // The analysis commands touch no device state; a sweep runs its points as child processes.
  try {
    if (*sweep) {
      sweep_options.self = std::filesystem::read_symlink("/proc/self/exe").string();
      const silodem::SweepPlan plan = silodem::load_sweep(sweep_file, overrides);
      if (sweep_dry) {
        std::printf("%s", silodem::describe_sweep(plan).c_str());
        return 0;
      }
      silodem::prepare_out_dir(sweep_options.out_dir, "--out");
      return silodem::run_sweep(plan, sweep_options, &ranks);
    }
    if (*fit) {
      fit_options.dim_given = fit->count("--dim") > 0;
      return silodem::run_fit_command(fit_options);
    }
    if (*plot) return silodem::run_plot_command(plot_dir, plot_dim, plot->count("--dim") > 0);
    if (*convert) {
      jn.J_given = convert->count("--J") > 0;
      jn.N_given = convert->count("--N") > 0;
      jn.J_err_given = convert->count("--J-err") > 0;
      if (!jn.csv.empty())
        for (const char* single : {"--J", "--N", "--J-err", "--json"})
          if (convert->count(single) > 0)
            throw std::invalid_argument(fmt::format(
                "{} is for one value; with --csv every row gives its own J, N and J_err "
                "(and the output is CSV): give one or the other",
                single));
      return silodem::run_convert_jn_command(jn);
    }
  } catch (const std::invalid_argument& e) {
    if (ranks.rank() == 0)  // every rank finds the same error
      std::fprintf(stderr, "silodem %s: error: %s\n",
                   *sweep ? "sweep" : (*fit ? "fit" : (*plot ? "plot" : "convert-jn")), e.what());
    return 2;
  } catch (const std::exception& e) {  // what failed while it ran: a write, a damaged file
    std::fprintf(stderr, "silodem %s: error: %s\n",
                 *sweep ? "sweep" : (*fit ? "fit" : (*plot ? "plot" : "convert-jn")), e.what());
    return 1;
  }
  const std::string given = *accuracy ? accuracy_scene : scene_path;
  const std::string where = *resume     ? resume_dir
                            : *ensemble ? "the ensemble's scenes"
                                        : (given.empty() ? "the default scene" : given);
  if (options.base.profile) silodem::Runtime::enable_kernel_timer();
  struct Report {
    bool on;
    ~Report() {
      if (on)
        std::fprintf(stderr, "time per kernel:\n%s",
                     silodem::Runtime::kernel_timer_report().c_str());
    }
  } report{options.base.profile};
  try {
    if (*accuracy) {
      try {
        silodem::prepare_out_dir(accuracy_out, "--out");
      } catch (const std::invalid_argument& e) {
        std::fprintf(stderr, "silodem: error: %s\n", e.what());
        return 2;
      }
      return silodem::run_accuracy_command(accuracy_scene, overrides, accuracy_out, accuracy_quick,
                                           options.base.quiet);
    }
    if (*resume) {
      const std::filesystem::path d(resume_dir);
      if (!std::filesystem::exists(d / "checkpoint.h5") &&
          std::filesystem::exists(d / "ensemble.json"))
        return silodem::resume_silo_ensemble(resume_dir, options);
      return silodem::resume_silo(resume_dir, options);
    }
    if (options.base.out_dir.empty()) options.base.out_dir = "silodem-out";
    // Once the scene has passed its checks (bad input leaves no directory behind), before
    // anything runs.
    auto out_ready = [&] {
      try {
        silodem::prepare_out_dir(options.base.out_dir, "--out", true, overwrite);
        return true;
      } catch (const std::invalid_argument& e) {
        std::fprintf(stderr, "silodem: error: %s\n", e.what());
        return false;
      }
    };
    auto scene_with = [&](const std::vector<std::string>& sets_given) {
      if (!scene_path.empty()) return silodem::load_scene(scene_path, sets_given);
      // The README's first command: the quasi-2D reference silo, a few avalanches.
      std::vector<std::string> sets = {"protocol.avalanches=5"};
      sets.insert(sets.end(), sets_given.begin(), sets_given.end());
      return silodem::parse_scene(silodem::kDefaultSceneToml, "silo/scenes/quasi2d.toml (built in)",
                                  ".", sets);
    };
    if (replicas > 0) {
      std::string base_toml = silodem::kDefaultSceneToml;
      if (!scene_path.empty()) {
        std::ifstream in(scene_path);
        std::stringstream ss;
        ss << in.rdbuf();
        base_toml = ss.str();
      }
      const auto sets = silodem::replica_overrides(base_toml, overrides, replicas);
      std::vector<silodem::EnsembleMember> members;
      for (const auto& s : sets) {
        silodem::EnsembleMember m;
        m.scene = scene_with(s);
        m.dir = (std::filesystem::path(options.base.out_dir) /
                 fmt::format("replica_{:03d}", members.size()))
                    .string();
        m.overrides = s;
        members.push_back(std::move(m));
      }
      if (!out_ready()) return 2;
      return silodem::run_silo_ensemble(
          members, {(std::filesystem::path(options.base.out_dir) / "ensemble.json").string()},
          options, false);
    }
    if (*ensemble) {
      std::vector<silodem::EnsembleMember> members;
      std::vector<std::string> records;
      std::set<std::string> seen;
      for (const std::string& d : ensemble_dirs) {
        const std::filesystem::path dir(d);
        // One directory twice would be two replicas writing the same files.
        if (!seen.insert(std::filesystem::weakly_canonical(dir).string()).second)
          throw std::invalid_argument(
              fmt::format("{} is given twice: each replica needs a directory of its own", d));
        silodem::EnsembleMember m;
        m.dir = d;
        if (!std::filesystem::exists(dir / "summary.json") &&
            !std::filesystem::exists(dir / "checkpoint.h5"))
          m.scene = silodem::load_scene((dir / "scene.toml").string());
        members.push_back(std::move(m));
        records.push_back((dir / "ensemble.json").string());
      }
      return silodem::run_silo_ensemble(members, records, options, true);
    }
    silodem::Scene scene = scene_with(overrides);
    if (scene.is_silo) {
      silodem::prepare_silo(scene);  // its time-step checks, before the directory
      if (!out_ready()) return 2;
      return silodem::run_silo(scene, options);
    }
    // A particle run has no checkpoint: these would be silently ignored.
    for (const char* silo_only : {"--checkpoint-every", "--stop-after-steps"})
      if (run->count(silo_only) > 0)
        throw std::invalid_argument(
            fmt::format("{} is for silo runs (they checkpoint and resume); a particle scene "
                        "runs its run.duration in one go",
                        silo_only));
    const silodem::PreparedRun prepared = silodem::prepare_run(scene);
    if (!out_ready()) return 2;
    return silodem::run_particles(prepared, options.base);
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "silodem: error in %s: %s\n", where.c_str(), e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "silodem: run failed: %s\n", e.what());
    return 1;
  }
}
