#include "host/shipped_files.hpp"

#include <spawn.h>
#include <sys/wait.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <stdexcept>

#include <fmt/core.h>
#include <fmt/ranges.h>

extern char** environ;

namespace silodem {
namespace fs = std::filesystem;

namespace {

// Where share/silodem may be: the environment's choice, then the install layout, then the
// build tree's (the binary at the top of the build folder).
std::vector<fs::path> candidates() {
  std::vector<fs::path> out;
  if (const char* d = std::getenv("SILODEM_DATA_DIR"); d && *d) out.emplace_back(d);
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const fs::path bin = exe.parent_path();
    out.push_back(bin / SILODEM_DATA_FROM_BIN);
    out.push_back(bin / "share" / "silodem");
  }
  return out;
}

std::string looked_at(const std::vector<fs::path>& where) {
  std::vector<std::string> s;
  for (const fs::path& p : where) s.push_back(p.lexically_normal().string());
  return fmt::format("{}", fmt::join(s, ", "));
}

}  // namespace

std::string shipped_dir() {
  const std::vector<fs::path> where = candidates();
  for (const fs::path& p : where)
    // The marker every shipped tree has: the built-in scene's file.
    if (fs::is_regular_file(p / "scenes" / "quasi2d.toml")) return p.lexically_normal().string();
  throw std::runtime_error(fmt::format(
      "silodem's shipped files (share/silodem: scripts, scenes, sweeps) are not where it looked "
      "({}); install with `cmake --install`, or set SILODEM_DATA_DIR to that folder",
      looked_at(where)));
}

std::string shipped_file(const std::string& relative) {
  const fs::path p = fs::path(shipped_dir()) / relative;
  if (!fs::exists(p))
    throw std::runtime_error(
        fmt::format("{}: not found among silodem's shipped files", p.string()));
  return p.string();
}

ScriptResult run_python_script(const std::string& script, const std::vector<std::string>& args) {
  const char* chosen = std::getenv("SILODEM_PYTHON");
  const std::string python = chosen && *chosen ? chosen : "/usr/bin/python3";
  std::vector<std::string> all = {python, script};
  all.insert(all.end(), args.begin(), args.end());
  ScriptResult r;
  r.command = fmt::format("{}", fmt::join(all, " "));
  std::vector<char*> argv;
  for (std::string& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = 0;
  // posix_spawnp: SILODEM_PYTHON may be a bare name on PATH.
  const int err = posix_spawnp(&pid, python.c_str(), nullptr, nullptr, argv.data(), environ);
  if (err != 0) {
    r.error = fmt::format("cannot start {}: {}", python, std::strerror(err));
    return r;
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0)
    if (errno != EINTR) {
      r.error = fmt::format("waiting for {}: {}", python, std::strerror(errno));
      return r;
    }
  if (!WIFEXITED(status))
    r.error = fmt::format("{} was killed by signal {}", python, WTERMSIG(status));
  else if (WEXITSTATUS(status) != 0)
    r.error = fmt::format("{} exited with status {}", python, WEXITSTATUS(status));
  r.ok = r.error.empty();
  return r;
}

ScriptResult run_shipped_script(const std::string& relative, const std::vector<std::string>& args) {
  try {
    return run_python_script(shipped_file(relative), args);
  } catch (const std::runtime_error& e) {
    ScriptResult r;
    r.command = fmt::format("{} {}", relative, fmt::join(args, " "));
    r.error = e.what();
    return r;
  }
}

}  // namespace silodem
