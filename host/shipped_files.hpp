// The files silodem ships beside its binary (scripts, scenes, sweeps, data), found relative to
// the running executable, so that an installed or moved silodem works without its source tree:
//   <prefix>/bin/silodem            <prefix>/share/silodem/...   (cmake --install)
//   <build>/silodem                 <build>/share/silodem/...    (the build tree)
// SILODEM_DATA_DIR in the environment names another share/silodem folder.
#pragma once

#include <string>
#include <vector>

namespace silodem {

// The share/silodem folder in use; throws std::runtime_error naming every place looked at.
std::string shipped_dir();
// shipped_dir() / relative, which must exist (same error otherwise).
std::string shipped_file(const std::string& relative);

// Runs `python3 script args...` without a shell (no character of an argument means anything
// but itself) and waits. The interpreter is $SILODEM_PYTHON, else Debian's /usr/bin/python3,
// which has h5py and matplotlib. Returns 0 on success, else a message saying what failed.
struct ScriptResult {
  bool ok = false;
  std::string command;  // as one would type it, for messages
  std::string error;    // empty when ok
};
ScriptResult run_python_script(const std::string& script, const std::vector<std::string>& args);
// The same for a shipped script (shipped_file(relative)); one that is missing is a failed run.
ScriptResult run_shipped_script(const std::string& relative, const std::vector<std::string>& args);

}  // namespace silodem
