// fuzz_config: bytes as the text of a config file, through the gateway's config loader and the
// twin's scene loader. Any input gives a config (or a scene) or that loader's own error
// (ConfigError, SceneError) with a message naming the file; never a crash, a hang or another
// exception type, which libFuzzer reports as a crash.

#include <spdlog/spdlog.h>

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "braccio/common/build_paths.hpp"
#include "braccio/server/config.hpp"
#include "braccio/sim/scene.hpp"
#include "fuzz_check.hpp"

namespace {

constexpr std::string_view kSource = "fuzz.yaml";

void check_error_names_the_file(const std::string& what) {
  FUZZ_CHECK(what.rfind(std::string(kSource) + ": ", 0) == 0 && what.size() > kSource.size() + 2,
             "the error does not start with the file's name and say what is wrong: '" + what + "'");
}

void load_config(std::string_view text) {
  using braccio::gateway::ConfigError;
  try {
    // Relative paths resolve against the assets' config folder, as for the real files; the
    // loader only names the files, it opens none of them.
    const braccio::gateway::Config c =
        braccio::gateway::parse_config(text, braccio::build_paths::config_dir(), kSource);
    const braccio::gateway::LimitsConfig& l = c.limits;
    FUZZ_CHECK(l.max_queue_depth >= 1, "limits.max_queue_depth accepted below 1");
    FUZZ_CHECK(
        l.default_speed_fraction >= 0.01 && l.default_speed_fraction <= 1.0,
        "limits.default_speed_fraction accepted at " + std::to_string(l.default_speed_fraction));
    FUZZ_CHECK(l.max_job_duration_s >= 1.0 && l.max_job_duration_s <= 3600.0,
               "limits.max_job_duration_s accepted at " + std::to_string(l.max_job_duration_s));
    FUZZ_CHECK(l.max_pending_bytes >= 2ull * l.max_frame_bytes,
               "limits.max_pending_bytes accepted below twice max_frame_bytes");
    FUZZ_CHECK(braccio::gateway::is_log_level(c.log_level),
               "log.level accepted as '" + c.log_level + "'");
  } catch (const ConfigError& e) {
    check_error_names_the_file(e.what());
  }
}

void load_scene(std::string_view text) {
  using braccio::sim::SceneError;
  try {
    const braccio::sim::Scene s = braccio::sim::parse_scene(text, kSource);
    FUZZ_CHECK(
        s.physics.step_s > 0.0 && s.physics.steps_per_frame() >= 1,
        "a scene accepted with a physics step of " + std::to_string(s.physics.step_s) + " s");
  } catch (const SceneError& e) {
    check_error_names_the_file(e.what());
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  load_config(text);
  load_scene(text);
  return 0;
}
