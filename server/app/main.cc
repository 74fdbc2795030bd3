// rendernoded: the render-node daemon. Wires configuration, signals and the Daemon together.
// Configuration layers: defaults, then the TOML file (--config or $RENDERNODE_CONFIG), then
// the environment (RENDERNODE_LISTEN, RENDERNODE_STATE_DIR, RENDERNODE_THREADS), then flags.
#include <pthread.h>
#include <signal.h>

#include <cstdlib>
#include <filesystem>
#include <optional>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>

#include "server/app/config_file.h"
#include "server/app/daemon.h"
#include "server/node/logging.h"

namespace {

template <typename T>
void Override(const std::optional<T>& flag, T* value) {
  if (flag) {
    *value = *flag;
  }
}

}  // namespace

int main(int argc, char** argv) {
  using rendernode::server::NodeConfig;
  const NodeConfig defaults;
  std::string config_path;
  std::optional<std::string> listen, state_dir;
  std::optional<int> threads, max_spp, max_width, max_height, max_depth, max_frames;
  CLI::App app{"rendernoded: render-farm node daemon (gRPC service rendernode.v1.RenderNode)"};
  app.footer(
      "Every setting can also come from the configuration file; see "
      "deploy/rendernoded.example.toml. Flags win over the environment, which wins over "
      "the file.");
  app.add_option("--config", config_path, "TOML configuration file (env RENDERNODE_CONFIG)");
  app.add_option("--listen", listen,
                 "Address to serve on, host:port (port 0 = any); default " + defaults.listen)
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  app.add_option("--state-dir", state_dir,
                 "Directory for the database, outputs and the lock file (default: " +
                     rendernode::server::DefaultStateDir() + ")");
  app.add_option("--threads", threads, "Render threads (0 = all cores)")
      ->check(CLI::Range(0, 1024));
  app.add_option("--max-spp", max_spp, "Largest samples per pixel a job may ask for")
      ->check(CLI::Range(1, 1 << 24));
  app.add_option("--max-width", max_width, "Largest image width")->check(CLI::Range(1, 1 << 20));
  app.add_option("--max-height", max_height, "Largest image height")->check(CLI::Range(1, 1 << 20));
  app.add_option("--max-depth", max_depth, "Largest path depth")->check(CLI::Range(1, 1 << 16));
  app.add_option("--max-frames", max_frames, "Most frames per job")->check(CLI::Range(1, 1 << 24));
  std::vector<std::string> roots;
  app.add_option("--root", roots,
                 "Directory jobs may read scenes from and write outputs to (repeatable; "
                 "replaces paths.roots)")
      ->check(CLI::ExistingDirectory);
  CLI11_PARSE(app, argc, argv);

  NodeConfig config;
  if (config_path.empty()) {
    if (const char* env = std::getenv("RENDERNODE_CONFIG"); env != nullptr && *env != '\0') {
      config_path = env;
    }
  }
  if (!config_path.empty()) {
    if (absl::Status s = rendernode::server::ApplyConfigFile(config_path, &config); !s.ok()) {
      rendernode::server::ServerLog()->critical("bad configuration: {}", s.ToString());
      return EXIT_FAILURE;
    }
  }
  if (absl::Status s = rendernode::server::ApplyEnvironment(&std::getenv, &config); !s.ok()) {
    rendernode::server::ServerLog()->critical("bad environment: {}", s.ToString());
    return EXIT_FAILURE;
  }
  Override(listen, &config.listen);
  Override(state_dir, &config.state_dir);
  Override(threads, &config.render_threads);
  Override(max_spp, &config.limits.max_samples_per_pixel);
  Override(max_width, &config.limits.max_width);
  Override(max_height, &config.limits.max_height);
  Override(max_depth, &config.limits.max_depth);
  Override(max_frames, &config.limits.max_frames_per_job);
  if (!roots.empty()) {
    config.roots.clear();
    for (const std::string& root : roots) {
      config.roots.push_back(std::filesystem::absolute(root).lexically_normal().string());
    }
  }

  // Signals are taken by one thread with sigwait; every other thread inherits the mask.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  auto daemon = rendernode::server::Daemon::Start(config);
  if (!daemon.ok()) {
    rendernode::server::ServerLog()->critical("cannot start: {}", daemon.status().ToString());
    return EXIT_FAILURE;
  }
  std::thread waiter([&] {
    int sig = 0;
    sigwait(&signals, &sig);
    rendernode::server::ServerLog()->info("received {}, draining",
                                          sig == SIGTERM ? "SIGTERM" : "SIGINT");
    (*daemon)->Shutdown();
  });
  (*daemon)->Wait();
  waiter.join();
  return EXIT_SUCCESS;
}
